"""Single-flight cost: compile time, warm run time and solver steps for built-in scenarios.

    python benchmarks/single_flight.py [SCENARIO ...] [--repeats N]

Prints one JSON line per scenario (compile and run timed apart, run time the median of N
warm calls) and a human table. Default scenarios: the NESC check cases with reference data.
"""

from __future__ import annotations

import argparse

import jax

from benchmarks._common import compile_time, emit, time_calls
from launchjax.cli import builtin_scenarios
from launchjax.scenario import load_scenario


def measure(name: str, repeats: int) -> dict:
    scenario = load_scenario(builtin_scenarios()[name])
    run = jax.jit(scenario.simulate)
    t_compile, compiled = compile_time(run, scenario.y0)
    traj = compiled(scenario.y0)
    timing = time_calls(compiled, scenario.y0, repeats=repeats)
    return {
        "what": "single_flight",
        "scenario": name,
        "n": 1,
        "compile_s": t_compile,
        **timing,
        "solver_steps": int(traj.num_steps),
        "status": traj.status_name(),
    }


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "scenarios", nargs="*", default=["nesc_01", "nesc_03", "nesc_06", "falcon9_ft"]
    )
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    rows = []
    for name in args.scenarios:
        record = measure(name, args.repeats)
        emit(record)
        rows.append(record)
    print(f"\n{'scenario':12s} {'compile [s]':>12s} {'run median [ms]':>16s} {'steps':>7s}")
    for r in rows:
        run_ms = 1e3 * r["median_s"]
        print(f"{r['scenario']:12s} {r['compile_s']:12.2f} {run_ms:16.3f} {r['solver_steps']:7d}")


if __name__ == "__main__":
    main()
