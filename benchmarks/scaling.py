"""Scaling: Monte Carlo throughput and peak memory vs batch size and vs campaign size.

    python -m benchmarks.scaling [--scenarios falcon9_ft nesc_06] [--batches 1 16 ... 4096]
        [--repeats N] [--sizes 1000 10000 ...] [--max-n N] [--chunk C] [--only batch|mc]
    python -m benchmarks.scaling --smoke

Batch sweep (`what = "scaling_batch"`): per scenario, batching (`--batching`: `MonteCarlo`'s
default "map", one flight after another inside the chunk's program, and/or "vmap", the chunk in
lockstep) and batch size B, one chunk of B dispersed samples through the campaign's compiled
program (`MonteCarlo.run_indices`; compile timed apart, the run time the median of `--repeats`
warm runs). Campaign-size sweep
(`what = "scaling_mc_size"`): `MonteCarlo.run(N, out=<temporary directory>, chunk=C)` end to
end, summaries only (Parquet, no histories), for N = 10^3, 10^4, ... up to `--max-n`, on the
cheapest campaign (NESC case 06 with two dispersions); its memory must not grow with N. Every
measurement runs in a fresh Python process, so its peak RSS is its own (as in
`benchmarks.montecarlo_throughput`; `--smoke` runs its two measurements in one process, so that
they share one compiled program).

Campaigns: `falcon9_ft` is the built-in campaign (launchjax/data/montecarlo/falcon9_ft.toml),
`nesc_06` the NESC 06 dropped sphere with C_D (5 %, normal) and east velocity (+-5 m/s,
uniform) dispersed (`NESC06_CAMPAIGN`); a campaign TOML path is accepted too. One JSON line
per measurement (fields `what`, `scenario`, `batch`, `n`, `trajectories_per_s`, `peak_rss_mib`,
... : plot throughput vs `batch` per `scenario`) and a table.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import tempfile

import numpy as np

from benchmarks._common import child_stdout, emit, time_calls
from benchmarks.montecarlo_throughput import peak_rss_mib, summary_run

NESC06_CAMPAIGN = """\
title = "NESC 06 dropped sphere: drag coefficient and east velocity dispersed (benchmark)"
scenario = "nesc_06"

[montecarlo]
output_step_s = 1.0
max_steps = 1024
seed = 0

[[dispersion]]
name = "cd"
path = "vehicle.aero.cd"
distribution = "normal"
sigma = 0.05
mode = "relative"

[[dispersion]]
name = "v_east"
path = "y0.v_i[1]"
distribution = "uniform"
lo = -5.0
hi = 5.0
"""
DEFAULT_BATCHES = {
    "nesc_06": (1, 4, 16, 64, 256, 1024, 4096),
    "falcon9_ft": (1, 16, 64, 256, 1024),
}
DEFAULT_SIZES = (1_000, 10_000, 100_000, 1_000_000)
DEFAULT_MAX_N = 10_000
MC_SCENARIO = "nesc_06"


def _campaign(name: str, tmp: pathlib.Path) -> str:
    """The campaign (built-in name or TOML path) measured for scenario `name`."""
    if name == "nesc_06":
        path = tmp / "nesc_06_drop.toml"
        path.write_text(NESC06_CAMPAIGN)
        return str(path)
    return name


def _measure_batch(mc, batch: int, repeats: int) -> dict:
    """One chunk of `batch` samples (0..batch-1): compile apart, then the median warm run."""
    indices = np.arange(batch)
    mc.compiled(batch)
    rss_compiled = peak_rss_mib()
    cols = mc.run_indices(indices, batch)  # first call: warm-up, outside the timing
    timing = time_calls(mc.run_indices, indices, batch, repeats=repeats)
    return {
        "what": "scaling_batch",
        "n": batch,
        "batch": batch,
        "batching": mc.batching,
        "compile_s": mc.compile_seconds[batch],
        **timing,
        "trajectories_per_s": batch / timing["median_s"],
        "ms_per_trajectory": 1e3 * timing["median_s"] / batch,
        "ok": int(np.count_nonzero(cols["status"] == 0)),
        "solver_steps_mean": float(np.mean(cols["solver_steps"])),
        "solver_steps_max": int(np.max(cols["solver_steps"])),
        "rss_compiled_mib": rss_compiled,
        "peak_rss_mib": peak_rss_mib(),
    }


def _measure_size(mc, n: int, chunk: int) -> dict:
    """`mc.run(n, out=<temporary directory>, chunk=chunk)` end to end, compiled beforehand."""
    run = summary_run(mc, n, chunk, prefix="launchjax-scaling-run-")
    return {"what": "scaling_mc_size", "n": n, "batch": chunk} | run


def _child(specs: list[dict]) -> None:
    """Measurements in this process, in order, on one loaded campaign (one compile per size)."""
    import launchjax

    campaign, scenario = specs[0]["campaign"], specs[0]["scenario"]
    mc = launchjax.load_campaign(campaign, batching=specs[0].get("batching", "map"))
    rss_loaded = peak_rss_mib()
    for spec in specs:
        if spec["kind"] == "batch":
            record = _measure_batch(mc, spec["batch"], spec["repeats"])
        else:
            record = _measure_size(mc, spec["n"], spec["chunk"])
        emit(record | {"scenario": scenario, "campaign": scenario, "rss_loaded_mib": rss_loaded})


def _run(specs: list[dict]) -> list[dict]:
    """Run `specs` in one fresh interpreter; its JSON records."""
    lines = [ln for ln in child_stdout("scaling", specs).splitlines() if ln.startswith("{")]
    for line in lines:
        print(line, flush=True)
    return [json.loads(line) for line in lines]


def _table(rows: list[dict]) -> str:
    head = (
        f"{'what':8s} {'scenario':11s} {'n':>8s} {'batch':>6s} {'compile [s]':>11s} "
        f"{'run [s]':>9s} {'traj/s':>9s} {'ms/traj':>8s} {'steps max':>9s} "
        f"{'RSS compiled':>12s} {'peak RSS [MiB]':>14s}"
    )
    lines = [head]
    for r in rows:
        kind = "batch" if r["what"] == "scaling_batch" else "mc_size"
        steps = r.get("solver_steps_max", "")
        lines.append(
            f"{kind:8s} {r['scenario']:11s} {r['n']:8d} {r['batch']:6d} {r['compile_s']:11.1f} "
            f"{r['median_s']:9.3f} {r['trajectories_per_s']:9.1f} {r['ms_per_trajectory']:8.3f} "
            f"{steps!s:>9s} {r['rss_compiled_mib']:12.0f} {r['peak_rss_mib']:14.0f}"
        )
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=list(DEFAULT_BATCHES))
    parser.add_argument("--batches", type=int, nargs="+", help="default: per scenario")
    parser.add_argument("--repeats", type=int, default=2, help="warm runs per batch size")
    parser.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES))
    parser.add_argument(
        "--max-n", type=int, default=DEFAULT_MAX_N, help="largest campaign size run (1000000: all)"
    )
    parser.add_argument("--chunk", type=int, default=1024, help="chunk of the size sweep")
    parser.add_argument("--only", choices=("batch", "mc"), help="run one sweep only")
    parser.add_argument(
        "--batching",
        nargs="+",
        choices=("map", "vmap"),
        default=["map", "vmap"],
        help="batchings of the batch sweep (both)",
    )
    parser.add_argument(
        "--smoke", action="store_true", help="nesc_06: batch 4, size 8 (chunk 4), one process"
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(json.loads(args.child))
        return
    if min([*(args.batches or [1]), *args.sizes, args.repeats, args.max_n, args.chunk]) < 1:
        parser.error("batch sizes, sizes, --repeats, --max-n and --chunk must be >= 1")
    if args.smoke:
        scenarios, repeats, sizes, chunk = ["nesc_06"], 1, [8], 4
        batches = {"nesc_06": [4]}
    else:
        scenarios, repeats, chunk = args.scenarios, args.repeats, args.chunk
        sizes = [n for n in args.sizes if n <= args.max_n]
        batches = {s: args.batches or DEFAULT_BATCHES.get(s, (1, 16, 256)) for s in scenarios}
    rows = []
    with tempfile.TemporaryDirectory(prefix="launchjax-scaling-") as tmp:
        tmp = pathlib.Path(tmp)
        runs = []  # each item: the specs of one fresh process
        if args.only != "mc":
            for name in scenarios:
                campaign = _campaign(name, tmp)
                for batching in ["map"] if args.smoke else args.batching:
                    base = dict(kind="batch", scenario=name, campaign=campaign, batching=batching)
                    runs += [[base | dict(batch=b, repeats=repeats)] for b in batches[name]]
        if args.only != "batch":
            base = dict(kind="mc", scenario=MC_SCENARIO, campaign=_campaign(MC_SCENARIO, tmp))
            runs += [[base | dict(n=n, chunk=min(chunk, n))] for n in sizes]
        if args.smoke:  # one process, one compiled program (batch 4 = chunk 4)
            runs = [[spec for run in runs for spec in run]]
        for specs in runs:
            rows += _run(specs)
    print()
    print(_table(rows))
    if args.only != "batch" and not args.smoke:
        skipped = [n for n in args.sizes if n > args.max_n]
        if skipped:
            print(f"campaign sizes not run (> --max-n {args.max_n}): {skipped}")


if __name__ == "__main__":
    main()
