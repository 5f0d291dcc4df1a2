"""Gradient cost: the loss, and its gradient by each adjoint, vs number of parameters.

    python -m benchmarks.gradient_cost [--config TOML] [--params 1 4 10] [--repeats N]
        [--modes loss reverse checkpointed forward] [--processes P]
    python -m benchmarks.gradient_cost --smoke

The workload is a tuning file (default the built-in falcon9_ft crosswind problem: the
closed-loop 200 s Falcon 9 ascent with its loss terms). For each number of parameters n
(the first n of the list below, which extends the file's own parameters with more guidance
and controller leaves) it compiles, apart: the loss alone (one forward flight), and the
gradient by the tuner's three adjoints: reverse mode (`launchjax.ReplayAdjoint`, the
default), diffrax's checkpointed reverse mode and forward mode (jacfwd). Then it times them
in `--repeats` rounds: in each round every mode is called a few times in a row (`BLOCK`),
the modes in alternating order, and a gradient's cost is its time over the loss's in the
same round (`{mode}_over_loss`: the median of those ratios; `_min`/`_max` their range), so
that the host's drift falls on both sides of each pair.

`--processes P` > 1 does that in P fresh processes, one after another (the first compiles,
the others load the programs from a persistent compilation cache they share), and pools
their rounds; `{mode}_process_over_loss` lists each process's median ratio. Why: one
program's speed differs 10-30 % between processes, and two programs' speeds can differ the
other way in the next process (the tuning loss took 1.86 ms in one suite run and 3.74 ms in
another, and its gradient read 5.75 x and 2.47 x of it; `docs/performance_history.md`,
twenty-third session). One JSON line per measurement, then a table; peak RSS of the
(first) measuring process. `--smoke` (for the tests: the smallest run that exercises the
script) times the loss alone, one round in each of two processes, for one parameter of
`SMOKE_CONFIG` (the NESC 06 drag coefficient, a 30 s sphere drop): even that problem's
gradients take 15-30 s each to compile (Falcon 9's over a minute); `--smoke --modes loss
forward` adds one. Fields of a mode not measured (`--modes`) are absent.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import resource
import statistics

from benchmarks._common import child_runs, emit

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT = "launchjax/data/tuning/falcon9_ft_crosswind.toml"
SMOKE_CONFIG = str(ROOT / "benchmarks" / "data" / "nesc_06_drag.toml")
EXTRA = [
    ("vehicle.command.guidance.kick_duration", "positive"),
    ("vehicle.command.guidance.blend_duration", "positive"),
    ("vehicle.command.zeta.values[0]", "positive"),
    ("vehicle.command.zeta.values[1]", "positive"),
    ("vehicle.command.omega_n_roll.values[0]", "positive"),
    ("vehicle.command.zeta_roll.values[0]", "positive"),
    ("vehicle.stages[0].engine.mass_flow", "positive"),
    ("vehicle.payload_mass", "positive"),
]
"""(path, transform) of the `launchjax.tuning.Parameter`s tuned after the file's own."""


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


MODES = ("loss", "reverse", "checkpointed", "forward")
GRADIENTS = MODES[1:]
BLOCK = 3
"""Calls of a mode in a row in each round; the round's time is the median of all but the
first: a program called right after another runs ~15-50 % slower once (measured, 2-core VM:
the Falcon 9 loss 3.2 and 2.5 ms after its gradient, then 2.0-2.8 ms), and a tuning loop
calls its gradient again and again."""


def time_rounds(config: str, n: int, rounds: int, modes) -> dict:
    """In this process: each mode compiled (or loaded from the persistent cache) and called
    once, then `rounds` rounds of `BLOCK` calls of each, the modes in alternating order. Per
    mode: compile seconds and each round's time (`BLOCK`); and the peak RSS."""
    import time

    import jax
    import jax.numpy as jnp

    from benchmarks._common import compile_time
    from launchjax.tuning import Parameter, Tuner
    from launchjax.tuning_config import load_tuning

    base, _ = load_tuning(config)
    params = (list(base.params) + [Parameter(*p) for p in EXTRA])[:n]
    u = jnp.zeros(n)
    idx = base._indices(0)
    calls, out = {}, {}
    for mode in (m for m in MODES if m in modes):
        tuner = Tuner(base.mc, params, base.terms, adjoint="reverse" if mode == "loss" else mode)
        fn = tuner._loss if mode == "loss" else tuner._grad
        t_compile, compiled = compile_time(fn, u, idx)
        jax.block_until_ready(compiled(u, idx))  # a first call, outside the timing
        calls[mode] = compiled
        out[mode] = {"compile_s": t_compile, "s": []}
    order = list(calls)
    for k in range(rounds):
        for mode in order if k % 2 == 0 else order[::-1]:
            block = []
            for _ in range(BLOCK):
                start = time.perf_counter()
                jax.block_until_ready(calls[mode](u, idx))
                block.append(time.perf_counter() - start)
            out[mode]["s"].append(statistics.median(block[1:]))
    return {"modes": out, "peak_rss_mib": _rss_mib()}


def measure(config: str, n: int, repeats: int, modes=MODES, processes: int = 1) -> dict:
    """The record for `n` parameters: per mode its compile time (the first process's) and
    call times over all rounds of all `processes`; per gradient its paired ratio to the loss."""
    if processes == 1:
        runs = [time_rounds(config, n, repeats, modes)]
    else:
        spec = {"config": config, "n": n, "rounds": repeats, "modes": list(modes)}
        runs = child_runs("gradient_cost", spec, processes)
    return pooled(config, n, repeats, runs)


def pooled(config: str, n: int, repeats: int, runs: list[dict]) -> dict:
    """The record of `time_rounds`' `runs` (one per process): per mode the median, min and
    max of all rounds' times; per gradient the median, min and max of its time over the
    loss's in each round, and each process's median of that."""
    record = {"what": "gradient_cost", "config": config, "n": n}
    for mode in runs[0]["modes"]:
        seconds = [s for run in runs for s in run["modes"][mode]["s"]]
        record[f"{mode}_compile_s"] = runs[0]["modes"][mode]["compile_s"]
        # (the later processes' from the cache: tracing and lowering, and loading)
        record[f"{mode}_process_compile_s"] = [run["modes"][mode]["compile_s"] for run in runs]
        record[f"{mode}_median_s"] = statistics.median(seconds)
        record[f"{mode}_min_s"] = min(seconds)
        record[f"{mode}_max_s"] = max(seconds)
    if "loss" in runs[0]["modes"]:
        for mode in (m for m in GRADIENTS if m in runs[0]["modes"]):
            per = [
                [g / f for g, f in zip(run["modes"][mode]["s"], run["modes"]["loss"]["s"])]
                for run in runs
            ]
            ratios = [x for p in per for x in p]
            record[f"{mode}_over_loss"] = statistics.median(ratios)
            record[f"{mode}_over_loss_min"] = min(ratios)
            record[f"{mode}_over_loss_max"] = max(ratios)
            record[f"{mode}_process_over_loss"] = [statistics.median(p) for p in per]
    record["peak_rss_mib"] = runs[0]["peak_rss_mib"]
    record["repeats"] = repeats
    record["processes"] = len(runs)
    return record


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", help=f"tuning TOML file (default {DEFAULT})")
    parser.add_argument("--params", type=int, nargs="+", help="numbers of parameters (1 4 10)")
    parser.add_argument("--repeats", type=int, help="rounds of timed calls per process (5)")
    parser.add_argument("--modes", nargs="+", choices=MODES, help="what to time (all four)")
    parser.add_argument(
        "--processes", type=int, help="fresh processes, one after another (1, this one)"
    )
    parser.add_argument(
        "--smoke", action="store_true", help="SMOKE_CONFIG, 1 parameter, the loss, 2 processes"
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(time_rounds(**json.loads(args.child))), flush=True)
        return
    smoke = dict(config=SMOKE_CONFIG, params=[1], repeats=1, modes=["loss"], processes=2)
    full = dict(config=DEFAULT, params=[1, 4, 10], repeats=5, modes=list(MODES), processes=1)
    for key, value in (smoke if args.smoke else full).items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if min(args.repeats, args.processes) < 1:
        parser.error("--repeats and --processes must be positive")
    rows = []
    for n in args.params:
        if not 1 <= n <= 4 + len(EXTRA):
            raise SystemExit(f"--params: each n must be in [1, {4 + len(EXTRA)}], got {n}")
        record = measure(args.config, n, args.repeats, args.modes, args.processes)
        emit(record)
        rows.append(record)
    print(_table(rows))


def _table(rows: list[dict]) -> str:
    def cell(r, key, scale=1.0, width=10, digits=1):
        v = r.get(key)
        return f"{'-':>{width}s}" if v is None else f"{scale * v:{width}.{digits}f}"

    head = "".join(f" {m + ' [ms]':>18s} {'x loss':>7s}" for m in GRADIENTS)
    lines = [f"\n{'n':>3s} {'loss [ms]':>10s}{head} {'compile ' + '/'.join(MODES) + ' [s]':>40s}"]
    for r in rows:
        compiles = "/".join(
            "-" if r.get(f"{m}_compile_s") is None else f"{r[f'{m}_compile_s']:.1f}" for m in MODES
        )
        cells = "".join(
            f" {cell(r, f'{m}_median_s', 1e3, 18)} {cell(r, f'{m}_over_loss', 1, 7, 2)}"
            for m in GRADIENTS
        )
        lines.append(f"{r['n']:3d} {cell(r, 'loss_median_s', 1e3)}{cells} {compiles:>40s}")
        for m in GRADIENTS:
            if r.get(f"{m}_over_loss") is not None:
                each = " ".join(f"{x:.2f}" for x in r[f"{m}_process_over_loss"])
                lines.append(
                    f"    {m} / loss: paired rounds {r[f'{m}_over_loss_min']:.2f}-"
                    f"{r[f'{m}_over_loss_max']:.2f}; per process {each}"
                )
    return "\n".join(lines)


if __name__ == "__main__":
    main()
