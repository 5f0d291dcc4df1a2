"""Gradient cost: the loss, and its gradient by each adjoint, vs number of parameters.

    python -m benchmarks.gradient_cost [--config TOML] [--params 1 4 10] [--repeats N]
        [--modes loss reverse checkpointed forward]
    python -m benchmarks.gradient_cost --smoke

The workload is a tuning file (default the built-in falcon9_ft crosswind problem: the
closed-loop 200 s Falcon 9 ascent with its loss terms). For each number of parameters n
(the first n of the list below, which extends the file's own parameters with more guidance
and controller leaves) it compiles and times, apart: the loss alone (one forward flight), and
the gradient by the tuner's three adjoints: reverse mode (`launchjax.ReplayAdjoint`, the
default), diffrax's checkpointed reverse mode and forward mode (jacfwd); and reports each
gradient's cost relative to the loss. One JSON line per measurement, then a
table; peak RSS of the process after each measurement. `--smoke` (for the tests: the smallest
run that exercises the script) times the loss alone, once, for one parameter of `SMOKE_CONFIG`
(the NESC 06 drag coefficient, a 30 s sphere drop): even that problem's gradients take 15-30 s
each to compile (Falcon 9's over a minute); `--smoke --modes loss forward` adds one. Fields of
a mode not measured (`--modes`) are absent.
"""

from __future__ import annotations

import argparse
import pathlib
import resource

import jax.numpy as jnp

from benchmarks._common import compile_time, emit, time_calls
from launchjax.tuning import Parameter, Tuner
from launchjax.tuning_config import load_tuning

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT = "launchjax/data/tuning/falcon9_ft_crosswind.toml"
SMOKE_CONFIG = str(ROOT / "benchmarks" / "data" / "nesc_06_drag.toml")
EXTRA = [
    Parameter("vehicle.command.guidance.kick_duration", "positive"),
    Parameter("vehicle.command.guidance.blend_duration", "positive"),
    Parameter("vehicle.command.zeta.values[0]", "positive"),
    Parameter("vehicle.command.zeta.values[1]", "positive"),
    Parameter("vehicle.command.omega_n_roll.values[0]", "positive"),
    Parameter("vehicle.command.zeta_roll.values[0]", "positive"),
    Parameter("vehicle.stages[0].engine.mass_flow", "positive"),
    Parameter("vehicle.payload_mass", "positive"),
]


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


MODES = ("loss", "reverse", "checkpointed", "forward")
GRADIENTS = MODES[1:]


def measure(config: str, n: int, repeats: int, modes=MODES) -> dict:
    base, _ = load_tuning(config)
    params = (list(base.params) + EXTRA)[:n]
    record = {"what": "gradient_cost", "config": config, "n": n}
    u = jnp.zeros(n)
    idx = base._indices(0)
    for mode in (m for m in MODES if m in modes):
        tuner = Tuner(base.mc, params, base.terms, adjoint="reverse" if mode == "loss" else mode)
        fn = tuner._loss if mode == "loss" else tuner._grad
        t_compile, compiled = compile_time(fn, u, idx)
        compiled(u, idx)
        timing = time_calls(compiled, u, idx, repeats=repeats)
        record[f"{mode}_compile_s"] = t_compile
        record[f"{mode}_median_s"] = timing["median_s"]
        record[f"{mode}_min_s"] = timing["min_s"]
        record[f"{mode}_max_s"] = timing["max_s"]
    for mode in GRADIENTS:
        if mode in modes and "loss" in modes:
            record[f"{mode}_over_loss"] = record[f"{mode}_median_s"] / record["loss_median_s"]
    record["peak_rss_mib"] = _rss_mib()
    record["repeats"] = repeats
    return record


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", help=f"tuning TOML file (default {DEFAULT})")
    parser.add_argument("--params", type=int, nargs="+", help="numbers of parameters (1 4 10)")
    parser.add_argument("--repeats", type=int, help="timed calls per measurement (5)")
    parser.add_argument("--modes", nargs="+", choices=MODES, help="what to time (all four)")
    parser.add_argument(
        "--smoke", action="store_true", help="SMOKE_CONFIG, 1 parameter, the loss only, once"
    )
    args = parser.parse_args(argv)
    smoke = dict(config=SMOKE_CONFIG, params=[1], repeats=1, modes=["loss"])
    full = dict(config=DEFAULT, params=[1, 4, 10], repeats=5, modes=list(MODES))
    for key, value in (smoke if args.smoke else full).items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    rows = []
    for n in args.params:
        if not 1 <= n <= 4 + len(EXTRA):
            raise SystemExit(f"--params: each n must be in [1, {4 + len(EXTRA)}], got {n}")
        record = measure(args.config, n, args.repeats, args.modes)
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
    return "\n".join(lines)


if __name__ == "__main__":
    main()
