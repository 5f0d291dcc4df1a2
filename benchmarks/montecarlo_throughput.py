"""Monte Carlo throughput: compile time, trajectories per second and peak memory vs chunk size.

    python -m benchmarks.montecarlo_throughput [--campaign NAME] [--chunks 1 16 64 256 1024]
        [--repeats N] [--summary N --workers W]
    python -m benchmarks.montecarlo_throughput --summary-only N [--chunk 256] [--workers W]
    python -m benchmarks.montecarlo_throughput --smoke

Chunk mode: per chunk size, compile the campaign's chunk program once (timed apart), then
fly one chunk of samples `--repeats` times (`MonteCarlo.run_indices`, results on the host;
the run time is the median). Summary mode: `MonteCarlo.run(N, out=<temporary directory>,
chunk=C)` end to end (files written), compiled first so that the run is timed alone; its
memory must not grow with N (`--summary N`: after the chunk mode's measurements). With
`--workers W` > 1 the chunks are flown by W worker
processes, each of which compiles the program itself: the run is timed end to end
(`run_s`: start, import, compile and flights of the workers), and `trajectories_per_s` is
N / (`run_s` - `compile_s`), `compile_s` being the first worker's; peak RSS is the parent's.
That rate still pays the workers' start (a few seconds); `steady_trajectories_per_s` is the
rate once they fly, from the run's own chunk times (`_steady_rate`).
Each measurement runs in a fresh Python process, so that its peak RSS
(`resource.getrusage(...).ru_maxrss`) is its own. Prints one JSON line per measurement and a
human table. `--smoke` (for the tests: the smallest run that exercises
the script) flies one chunk of 4 samples of the cheapest campaign, `SMOKE_CAMPAIGN` (NESC 06
with two dispersions), unless `--campaign` is given, and a summary run of 20 samples in
chunks of 4 by 2 workers.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import sys
import tempfile
import time
from unittest import mock

import numpy as np

from benchmarks._common import CACHE_ENV, child_stdout, emit, time_calls

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_CAMPAIGN = "falcon9_ft"
DEFAULT_CHUNKS = (1, 16, 64, 256, 1024)
SMOKE_CAMPAIGN = str(ROOT / "benchmarks" / "data" / "nesc_06_drop.toml")
SMOKE_CHUNKS = (4,)
SMOKE_SUMMARY = (20, 4, 2)
"""The smoke run's summary run: samples, chunk, worker processes (the workers' path)."""


def peak_rss_mib() -> float:
    """Peak resident set size of this process so far [MiB] (ru_maxrss: KiB on Linux, bytes
    on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def _load(campaign: str):
    import launchjax

    mc = launchjax.load_campaign(campaign)
    return mc, peak_rss_mib()


def measure_chunk(campaign: str, chunk: int, repeats: int) -> dict:
    """Compile time and warm run time of one chunk of `chunk` samples (0..chunk-1)."""
    mc, rss_loaded = _load(campaign)
    mc.compiled(chunk)
    rss_compiled = peak_rss_mib()
    indices = np.arange(chunk)
    cols = mc.run_indices(indices, chunk)  # first call: warm-up, outside the timing
    timing = time_calls(mc.run_indices, indices, chunk, repeats=repeats)
    steps = cols["solver_steps"]
    return {
        "what": "montecarlo_chunk",
        "campaign": campaign,
        "n": chunk,
        "chunk": chunk,
        "batching": mc.batching,
        "compile_s": mc.compile_seconds[chunk],
        **timing,
        "trajectories_per_s": chunk / timing["median_s"],
        "ms_per_trajectory": 1e3 * timing["median_s"] / chunk,
        "ok": int(np.count_nonzero(cols["status"] == 0)),
        "solver_steps_mean": float(np.mean(steps)),
        "solver_steps_max": int(np.max(steps)),
        "rss_loaded_mib": rss_loaded,
        "rss_compiled_mib": rss_compiled,
        "peak_rss_mib": peak_rss_mib(),
    }


def _timed_run(mc, n: int, chunk: int, prefix: str, workers: int):
    """(wall time [s], status counts, size of the files [bytes], chunks) of `mc.run(n, ...)`
    into a temporary directory; chunks: (samples, seconds) of each, from the run's manifest."""
    with tempfile.TemporaryDirectory(prefix=prefix) as out:
        start = time.perf_counter()
        result = mc.run(n, out=out, chunk=chunk, progress=False, workers=workers)
        run_s = time.perf_counter() - start
        counts = result.status_counts()
        disk = sum(p.stat().st_size for p in pathlib.Path(out).rglob("*") if p.is_file())
    records = result.manifest["chunks"].values()
    chunks = [(rec["stop"] - rec["start"], rec["seconds"]) for rec in records]
    return run_s, counts, disk, chunks


def _steady_rate(chunks, chunk: int, workers: int) -> dict:
    """The flights/s of `workers` worker processes once they fly, from the run's own chunk
    times (`MonteCarlo.run` records each chunk's seconds in its manifest).

    Each worker's first chunk holds its compile, so the `workers` slowest chunks are left out
    (a compile takes tens of seconds, a chunk of flights about one), and so is a short last
    chunk (padded: it flies `chunk` samples and counts fewer). The others ran while the
    workers flew side by side, each at its chunk's samples / seconds: the rate is `workers`
    x their samples / their seconds; null with fewer of them than workers. It leaves out
    the gaps between a worker's chunks (its results' transfer), and it is as noisy as the
    chunks' times: within one run of 2048 samples they spread 0.57-1.10 s for chunks of 256
    on the 2-core VM (0.56-0.68 s for one process alone), and two such runs gave 683 and
    815 flights/s. (It was the difference of two more runs' flying times, of N and 2 N
    samples, each less its first worker's compile; that compile, from the persistent cache,
    varied by seconds between runs, and the rate with it: 1872 flights/s once, 4096 samples
    in 2.2 s, on two cores that fly ~470 each.)
    """
    full = sorted(seconds for samples, seconds in chunks if samples == chunk)
    steady = full[: max(len(full) - workers, 0)]
    # Fewer such chunks than workers: some worker may have flown none of them, and they were
    # not flown side by side (null, as in the smoke run's short runs).
    enough = len(steady) >= workers and sum(steady) > 0
    rate = workers * chunk * len(steady) / sum(steady) if enough else None
    return {"steady_chunk_s": steady, "steady_trajectories_per_s": rate}


def summary_run(
    mc, n: int, chunk: int, prefix: str = "launchjax-mc-bench-", workers: int = 1
) -> dict:
    """`mc.run(n, out=<temporary directory>, chunk=chunk, workers=workers)` end to end,
    compiled beforehand (by the workers, with more than one, within the run): the record's
    timing, status, output size and memory fields. With workers, also their steady rate
    (`_steady_rate`)."""
    if workers == 1:
        mc.compiled(chunk)  # run() pads a short last chunk: one program for every chunk
    rss_compiled = peak_rss_mib()
    if workers == 1:
        run_s, counts, disk, _ = _timed_run(mc, n, chunk, prefix, workers)
        compile_s, steady = mc.compile_seconds[chunk], {}
    else:
        # The workers are spawned with this environment: each imports launchjax, which
        # switches the persistent compilation cache on there; an empty one, so that they
        # compile (patch.dict restores the variable).
        with (
            tempfile.TemporaryDirectory(prefix="launchjax-mc-bench-cache-") as cache,
            mock.patch.dict(os.environ, {CACHE_ENV: cache}),
        ):
            run_s, counts, disk, chunks = _timed_run(mc, n, chunk, prefix, workers)
            compile_s = mc.compile_seconds[chunk]
            steady = _steady_rate(chunks, chunk, workers)
    flying_s = run_s if workers == 1 else run_s - compile_s
    rate = n / flying_s
    return {
        "n": n,
        "chunk": chunk,
        "workers": workers,
        "compile_s": compile_s,
        "run_s": run_s,
        "median_s": run_s,
        "min_s": run_s,
        "max_s": run_s,
        "repeats": 1,
        "trajectories_per_s": rate,
        "ms_per_trajectory": 1e3 * flying_s / n,
        "steady_trajectories_per_s": rate,
        **steady,
        "status": counts,
        "output_mib": disk / 2**20,
        "rss_compiled_mib": rss_compiled,
        "peak_rss_mib": peak_rss_mib(),
    }


def measure_summary(campaign: str, n: int, chunk: int, workers: int = 1) -> dict:
    """`MonteCarlo.run(n, out=<temporary directory>, chunk=chunk, workers=workers)` end to
    end, compile apart."""
    mc, rss_loaded = _load(campaign)
    record = {"what": "montecarlo_summary", "campaign": campaign}
    return record | summary_run(mc, n, chunk, workers=workers) | {"rss_loaded_mib": rss_loaded}


def _in_child(spec: dict) -> dict:
    """Run one measurement in a fresh interpreter (own peak RSS); returns its record."""
    line = child_stdout("montecarlo_throughput", spec).strip().splitlines()[-1]
    print(line, flush=True)
    return json.loads(line)


def _table(rows: list[dict]) -> str:
    head = (
        f"{'what':8s} {'n':>7s} {'chunk':>6s} {'compile [s]':>12s} {'run median [s]':>15s} "
        f"{'traj/s':>9s} {'ms/traj':>9s} {'RSS compiled [MiB]':>19s} {'peak RSS [MiB]':>15s}"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"{r['what'].removeprefix('montecarlo_'):8s} {r['n']:7d} {r['chunk']:6d} "
            f"{r['compile_s']:12.1f} {r['median_s']:15.3f} {r['trajectories_per_s']:9.1f} "
            f"{r['ms_per_trajectory']:9.2f} {r['rss_compiled_mib']:19.0f} {r['peak_rss_mib']:15.0f}"
        )
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--campaign", help=f"built-in name or TOML path (default {DEFAULT_CAMPAIGN})"
    )
    parser.add_argument("--chunks", type=int, nargs="+", default=list(DEFAULT_CHUNKS))
    parser.add_argument("--repeats", type=int, default=3, help="warm runs per chunk size")
    parser.add_argument(
        "--summary-only", type=int, metavar="N", help="run N samples end to end instead"
    )
    parser.add_argument(
        "--summary", type=int, metavar="N", help="also run N samples end to end, after the chunks"
    )
    parser.add_argument("--chunk", type=int, default=256, help="chunk of a summary run")
    parser.add_argument("--workers", type=int, default=1, help="worker processes of a summary run")
    parser.add_argument(
        "--smoke",
        action="store_true",
        help="one chunk of 4 of NESC 06 (SMOKE_CAMPAIGN), once, and 20 samples in 2 workers",
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.campaign is None:
        args.campaign = SMOKE_CAMPAIGN if args.smoke else DEFAULT_CAMPAIGN
    sizes = [*args.chunks, args.chunk, args.repeats, args.workers]
    sizes += [args.summary_only or 1, args.summary or 1]
    if min(sizes) < 1:
        parser.error("chunk sizes, --chunk, --repeats, --summary(-only), --workers must be >= 1")
    if args.child:
        spec = json.loads(args.child)
        kind = spec.pop("kind")
        emit(measure_chunk(**spec) if kind == "chunk" else measure_summary(**spec))
        return

    def summary(n, chunk=args.chunk, workers=args.workers):
        return dict(kind="summary", campaign=args.campaign, n=n, chunk=chunk, workers=workers)

    if args.summary_only is not None:
        specs = [summary(args.summary_only)]
    else:
        chunks, repeats = (SMOKE_CHUNKS, 1) if args.smoke else (args.chunks, args.repeats)
        specs = [
            dict(kind="chunk", campaign=args.campaign, chunk=c, repeats=repeats) for c in chunks
        ]
        if args.summary is not None:
            specs.append(summary(args.summary))
        elif args.smoke:
            specs.append(summary(*SMOKE_SUMMARY))
    rows = [_in_child(s) for s in specs]
    print()
    print(_table(rows))


if __name__ == "__main__":
    main()
