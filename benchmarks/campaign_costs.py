"""What the parts of a Monte Carlo campaign cost: paired timings of its variants in one process.

    python -m benchmarks.campaign_costs [--campaign NAME] [--chunk 64] [--rounds 12]
                                        [--processes 3] [--variants no_alpha_stop bosh3 ...]
    python -m benchmarks.campaign_costs --smoke

Each variant is the campaign with one thing changed (`MonteCarlo.replace`):

    as_configured     the campaign itself: the reference of every ratio
    no_alpha_stop     no loss-of-control stop (`Limits.stop_on_alpha` off: no
                      `events.IncidenceLimit`, whose condition needs the air data at every
                      step's end); only where the campaign has one
    no_extra_events   the model's non-terminal events left out (each splits a flight into
                      one more solve, and adds a condition); only where it has some
    two_outputs       output times [t0, t1] instead of the campaign's grid: what saving and
                      summarising the rows costs (a timing variant: its summaries come from
                      two rows)
    bosh3             Bosh3 instead of the campaign's solver (3 evaluations a step, not 6)
    tolerance_x10     tolerances 10 x looser

Each of `--processes` fresh processes (one after another) compiles every variant (the first;
the others load the programs from a persistent cache they share), then flies them in rounds:
in each round every variant flies the same chunk of samples (a new chunk each round) in
alternating order, and its `ratio` is its time over the reference's in that round (median,
min and max over all rounds of all processes). The host's drift falls on both sides of each
pair. Several processes because two programs compared in one process can still come out
10-30 % off, and separate processes differ more than rounds within one: the campaign and a
variant of it flew interleaved rounds 28 % apart in one process and 8 % apart the other way
in the next, and one executable, loaded into six fresh processes in a row, flew a chunk at
1.93-2.49 ms per flight, each process steady within itself (`docs/performance_history.md`,
twenty-third session); `process_ms_per_trajectory` shows the spread. A variant changes
what the campaign computes, so only the as-configured numbers are the campaign's; the others
say what a part costs. One JSON line per variant, then a table. `--smoke` flies NESC 06
drops (the cheapest campaign, `montecarlo_throughput.SMOKE_CAMPAIGN`): chunks of 4, two
rounds, two processes.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time

import numpy as np

from benchmarks._common import child_runs, emit
from benchmarks.montecarlo_throughput import SMOKE_CAMPAIGN

DEFAULT_CAMPAIGN = "falcon9_ft"
DEFAULT_VARIANTS = ("no_alpha_stop", "no_extra_events", "two_outputs", "bosh3")
ALL_VARIANTS = ("as_configured", *DEFAULT_VARIANTS, "tolerance_x10")
SMOKE_VARIANTS = ("two_outputs",)


def variant(mc, name: str):
    """(campaign, description) of variant `name` of campaign `mc`; None where it does not
    apply (nothing to leave out)."""
    import equinox as eqx  # (imports JAX: in the measuring process only, as the others)

    if name == "as_configured":
        return mc, "the campaign as configured"
    if name == "no_alpha_stop":
        if mc.limits.max_alpha is None or not mc.limits.stop_on_alpha:
            return None
        limits = dataclasses.replace(mc.limits, stop_on_alpha=False)
        return mc.replace(limits=limits), "without the loss-of-control stop (IncidenceLimit)"
    if name == "no_extra_events":
        kept = tuple(e for e in mc.model.events if e.terminal)
        if len(kept) == len(mc.model.events):
            return None
        left = ", ".join(e.name for e in mc.model.events if not e.terminal)
        model = eqx.tree_at(lambda m: m.events, mc.model, kept)
        return mc.replace(model=model), f"without the non-terminal events ({left})"
    if name == "two_outputs":
        ts = np.array([mc.ts[0], mc.ts[-1]])
        return mc.replace(ts=ts), f"2 output times instead of {mc.ts.size}"
    if name == "bosh3":
        if mc.solver == "bosh3":
            return None
        return mc.replace(solver="bosh3"), f"bosh3 instead of {mc.solver}"
    if name == "tolerance_x10":
        return mc.replace(tolerance=mc.tolerance.scaled(10.0)), "tolerances 10 x looser"
    raise ValueError(f"unknown variant {name!r}; known: {', '.join(ALL_VARIANTS)}")


def fly_rounds(campaign: str, chunk: int, rounds: int, names) -> dict:
    """In this process: every variant that applies compiled (or loaded from the persistent
    cache), then `rounds` rounds of the same chunks in alternating order. Per variant: its
    description, compile seconds, chunk seconds per round, statuses and solver steps."""
    import launchjax

    base = launchjax.load_campaign(campaign)
    runs = {}
    for name in ("as_configured", *[n for n in names if n != "as_configured"]):
        made = variant(base, name)
        if made is None:
            continue
        mc, description = made
        mc.compiled(chunk)
        mc.run_indices(np.arange(chunk), chunk)  # a first call, outside the timing
        runs[name] = {"description": description, "mc": mc, "s": [], "status": [], "steps": []}
    order = list(runs)
    for k in range(rounds):
        indices = np.arange(chunk * (k + 1), chunk * (k + 2))
        for name in order if k % 2 == 0 else order[::-1]:
            run = runs[name]
            start = time.perf_counter()
            cols = run["mc"].run_indices(indices, chunk)
            run["s"].append(time.perf_counter() - start)
            run["status"] += cols["status"].tolist()
            run["steps"] += cols["solver_steps"].tolist()
    for run in runs.values():
        run["compile_s"] = run.pop("mc").compile_seconds[chunk]
    return runs


def measure(campaign: str, chunk: int, rounds: int, names, processes: int) -> list[dict]:
    """One record per variant that applies, from `processes` fresh processes (each flying
    `rounds` paired rounds; the first compiles, the others load from a shared persistent
    cache): compile time, chunk times, paired ratios over all rounds."""
    spec = {"campaign": campaign, "chunk": chunk, "rounds": rounds, "names": list(names)}
    per_process = child_runs("campaign_costs", spec, processes)  # each child's `fly_rounds`
    reference = [np.array(p["as_configured"]["s"]) for p in per_process]
    records = []
    for name, first in per_process[0].items():
        seconds = np.concatenate([p[name]["s"] for p in per_process])
        pairs = zip(per_process, reference)
        ratio = np.concatenate([np.array(p[name]["s"]) / ref for p, ref in pairs])
        status = np.concatenate([p[name]["status"] for p in per_process])
        steps = np.concatenate([p[name]["steps"] for p in per_process])
        median = float(np.median(seconds))
        records.append(
            {
                "what": "campaign_cost",
                "campaign": campaign,
                "variant": name,
                "description": first["description"],
                "n": chunk,
                "chunk": chunk,
                "rounds": rounds,
                "processes": processes,
                "compile_s": first["compile_s"],
                "median_s": median,
                "min_s": float(seconds.min()),
                "max_s": float(seconds.max()),
                "repeats": int(seconds.size),
                "ms_per_trajectory": 1e3 * median / chunk,
                # each process's median [ms per flight]: the spread between processes
                "process_ms_per_trajectory": [
                    1e3 * statistics.median(p[name]["s"]) / chunk for p in per_process
                ],
                "ratio_median": float(np.median(ratio)),
                "ratio_min": float(ratio.min()),
                "ratio_max": float(ratio.max()),
                "solver_steps_mean": float(np.mean(steps)),
                "ok": int(np.count_nonzero(status == 0)),
                "samples": int(status.size),
            }
        )
    return records


def _table(records: list[dict]) -> str:
    head = f"{'variant':16s} {'compile [s]':>11s} {'ms/flight':>9s} {'ratio':>7s} {'range':>13s} "
    lines = [head + f"{'steps':>7s} {'ok':>9s}  {'ms/flight per process':22s} what"]
    for r in records:
        spread = f"{r['ratio_min']:.3f}-{r['ratio_max']:.3f}"
        each = " ".join(f"{x:.2f}" for x in r["process_ms_per_trajectory"])
        lines.append(
            f"{r['variant']:16s} {r['compile_s']:11.1f} {r['ms_per_trajectory']:9.3f} "
            f"{r['ratio_median']:7.3f} {spread:>13s} {r['solver_steps_mean']:7.1f} "
            f"{r['ok']:4d}/{r['samples']:<4d}  {each:22s} {r['description']}"
        )
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--campaign", default=DEFAULT_CAMPAIGN, help="built-in name or file")
    parser.add_argument("--chunk", type=int, default=64, help="samples per chunk")
    parser.add_argument("--rounds", type=int, default=12, help="chunks each variant flies")
    parser.add_argument(
        "--variants", nargs="+", default=list(DEFAULT_VARIANTS), choices=ALL_VARIANTS
    )
    parser.add_argument(
        "--processes", type=int, default=3, help="fresh processes, one after another"
    )
    parser.add_argument(
        "--smoke", action="store_true", help="NESC 06, chunks of 4, 2 rounds, 2 processes"
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(fly_rounds(**json.loads(args.child))), flush=True)
        return
    if args.smoke:
        args.campaign, args.chunk, args.rounds, args.processes = SMOKE_CAMPAIGN, 4, 2, 2
        args.variants = list(SMOKE_VARIANTS)
    if min(args.chunk, args.rounds, args.processes) < 1:
        parser.error("--chunk, --rounds and --processes must be positive")
    records = measure(args.campaign, args.chunk, args.rounds, args.variants, args.processes)
    for r in records:
        emit(r)
    print()
    print(_table(records))


if __name__ == "__main__":
    main()
