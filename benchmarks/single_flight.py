"""Single-flight cost: compile time (cold, and warm from the persistent compilation cache), warm
run time, solver steps and vector-field evaluations, per built-in scenario.

    python -m benchmarks.single_flight [SCENARIO ...] [--repeats N] [--no-cache-check]
        [--no-count]
    python -m benchmarks.single_flight --smoke

Per scenario, two fresh Python processes share a new, empty compilation-cache directory
(`launchjax.enable_compilation_cache`, as `launchjax run` does):

1. cold: import launchjax, load the scenario, fly it once with `scenario.simulate()` (what
   `launchjax run` does: trace, lower and store the program (`launchjax.programs`), compile it
   (XLA; the executable is written to the cache), run), then `--repeats` timed warm flights
   of `scenario.simulate()` (median); then, unless `--no-count`, fly once more with a vector
   field that counts its calls (a separate program with a host callback, never cached and not
   timed).
2. warm cache: the same in a new process, which loads the stored program and the executable.

Per process: `import_s`, `load_s`, `program` ("stored": traced and stored; "loaded": read from
the store; "traced": not storable), `executable` ("loaded": the program's stored executable was
run; "compiled": XLA compiled it or JAX's cache had it), `first_flight_s` (the first flight's
wall time, with its CPU time `first_flight_cpu_s`) and, within it, `lower_s` (tracing and
lowering) and `xla_compile_s` (compile or cache load) as JAX's `jax.monitoring` duration events
give them (a process that loads a stored executable, `launchjax.programs`, neither lowers nor
compiles: both 0, and the load is in `first_flight_s`, also recorded as
`warm_cache_first_flight_s`); `start_s`, the wall time from launching the process to the first
flight's result (what `launchjax run` waits before it can write anything), plus the
persistent-cache hits and misses of the first flight. `compile_s` = `lower_s` + `xla_compile_s`
of the cold process. Prints one JSON line per scenario and a table; the issue's targets (warm
flight <= 5 ms, cold compile <= 10 s, warm-cache start <= 2 s) are reported, not asserted.
`--smoke` (for the tests: the smallest run that exercises the script): NESC 06, 3 repeats,
evaluations not counted.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import tempfile
import time

from benchmarks._common import child_stdout

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_SCENARIOS = ("nesc_01", "nesc_03", "nesc_06", "falcon9_ft")
SMOKE_SCENARIOS = ("nesc_06",)
TARGETS = {"median_s": 0.005, "compile_s": 10.0, "warm_cache_start_s": 2.0}
"""Issue targets [s]: one warm flight, a cold compile, a warm-cache start."""


def _cache_events():
    """Counters of JAX's persistent-cache hits and misses (`jax.monitoring` events)."""
    import jax

    counts = {"hits": 0, "misses": 0}

    def listen(event, **kwargs):
        if event.endswith("/compilation_cache/cache_hits"):
            counts["hits"] += 1
        elif event.endswith("/compilation_cache/cache_misses"):
            counts["misses"] += 1

    jax.monitoring.register_event_listener(listen)
    return counts


def evaluations_per_step(solver: str) -> int:
    """New vector-field evaluations per step of a `simulate` solver, from its Butcher tableau
    (stages, less one when the last stage is the next step's first: FSAL)."""
    from launchjax.simulate import SOLVERS

    tableau = getattr(SOLVERS[solver], "tableau", None)
    if tableau is None:  # Euler
        return 1
    stages = len(tableau.c) + 1
    return stages - 1 if tableau.fsal else stages


def count_evaluations(scenario) -> int:
    """Vector-field evaluations of one flight of `scenario`: the flight traced again with a
    vector field that counts its calls on the host (`jax.debug.callback`)."""
    import importlib

    import jax

    sim = importlib.import_module("launchjax.simulate")  # the module (the package exports the
    calls = [0]  # function `simulate` under the same name)
    original = sim.vector_field

    def counted(t, y, args):
        jax.debug.callback(lambda: calls.__setitem__(0, calls[0] + 1))
        return original(t, y, args)

    kwargs = scenario.options()
    sim.vector_field = counted  # read by `simulate` when it builds its ODETerm (at trace time)
    try:
        fly = jax.jit(lambda y0: sim.simulate(scenario.vehicle, scenario.env, y0, **kwargs))
        jax.block_until_ready(fly(scenario.y0))
        jax.effects_barrier()
    finally:
        sim.vector_field = original
    return calls[0]


def _durations():
    """Seconds JAX spends tracing, lowering and compiling (XLA, or loading from the cache),
    summed from its `jax.monitoring` duration events."""
    import jax

    kinds = {
        "/jax/core/compile/jaxpr_trace_duration": "trace",
        "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
        "/jax/core/compile/backend_compile_duration": "xla",
    }
    totals = dict.fromkeys(kinds.values(), 0.0)

    def listen(event, duration, **kwargs):
        if event in kinds:
            totals[kinds[event]] += duration

    jax.monitoring.register_event_duration_secs_listener(listen)
    return totals


def measure_process(name: str, repeats: int, count: bool, launched: float) -> dict:
    """One process's measurement (run by `--child`): see the module docstring."""
    start = time.perf_counter()
    import launchjax

    import_s = time.perf_counter() - start
    launchjax.enable_compilation_cache()  # LAUNCHJAX_CACHE_DIR, set by the parent
    import jax

    from benchmarks._common import machine, time_calls
    from launchjax import programs
    from launchjax.cli import builtin_scenarios

    events = _cache_events()
    start = time.perf_counter()
    scenario = launchjax.load_scenario(builtin_scenarios()[name])
    load_s = time.perf_counter() - start
    args = (scenario.vehicle, scenario.env, scenario.y0)
    key = programs.program_key("simulate", args, scenario.options())
    stored = key is not None and (programs.store_dir() / f"{key}.jaxexport").is_file()
    executable = key is not None and programs.executable_file(key).is_file()
    durations, before = _durations(), dict(events)
    start, cpu = time.perf_counter(), time.process_time()
    traj = jax.block_until_ready(scenario.simulate())  # what `launchjax run` does
    first_flight_s, first_flight_cpu_s = time.perf_counter() - start, time.process_time() - cpu
    start_s = time.time() - launched
    record = {
        "import_s": import_s,
        "load_s": load_s,
        "program": "loaded" if stored else ("stored" if key is not None else "traced"),
        "executable": "loaded" if executable else "compiled",
        "lower_s": durations["trace"] + durations["lower"],
        "xla_compile_s": durations["xla"],
        "first_flight_s": first_flight_s,
        "first_flight_cpu_s": first_flight_cpu_s,
        "start_s": start_s,
        "cache_hits": events["hits"] - before["hits"],
        "cache_misses": events["misses"] - before["misses"],
        **time_calls(scenario.simulate, repeats=repeats),
        "solver": scenario.solver,
        "solver_steps": int(traj.num_steps),
        "status": traj.status_name(),
        "eqx_on_error": os.environ.get("EQX_ON_ERROR", "raise"),
        "machine": machine(),
    }
    record["vf_evals_per_step_of_solver"] = evaluations_per_step(scenario.solver)
    if count:
        record["vf_evals"] = count_evaluations(scenario)
    return record


def _child(spec: dict, env: dict) -> dict:
    """Run `measure_process(**spec)` in a fresh interpreter with `env` added; its record."""
    return json.loads(child_stdout("single_flight", spec, env).strip().splitlines()[-1])


def measure(name: str, repeats: int, cache_check: bool = True, count: bool = True) -> dict:
    """Cold and warm-cache processes for one scenario; the merged record."""
    with tempfile.TemporaryDirectory(prefix="launchjax-cache-bench-") as cache:
        env = {"LAUNCHJAX_CACHE_DIR": cache}
        spec = dict(name=name, repeats=repeats, count=count)
        cold = _child(spec | dict(launched=time.time()), env)
        warm = None
        if cache_check:
            spec = dict(name=name, repeats=min(repeats, 3), count=False)
            warm = _child(spec | dict(launched=time.time()), env)
        files = [p for p in pathlib.Path(cache).rglob("*") if p.is_file()]
        cache_mib = sum(p.stat().st_size for p in files) / 2**20
    record = {
        "what": "single_flight",
        "scenario": name,
        "n": 1,
        "compile_s": cold["lower_s"] + cold["xla_compile_s"],
        **{k: cold[k] for k in ("median_s", "min_s", "max_s", "repeats")},
        "solver": cold["solver"],
        "solver_steps": cold["solver_steps"],
        "status": cold["status"],
        "cold": cold,
    }
    record["vf_evals_per_step_of_solver"] = cold["vf_evals_per_step_of_solver"]
    if count:
        record["vf_evals"] = cold["vf_evals"]
        record["vf_evals_per_step"] = cold["vf_evals"] / max(cold["solver_steps"], 1)
    if warm is not None:
        warm.pop("machine", None)
        record |= {
            "warm_cache_compile_s": warm["lower_s"] + warm["xla_compile_s"],
            "warm_cache_first_flight_s": warm["first_flight_s"],
            "warm_cache_start_s": warm["start_s"],
            "warm_cache_hits": warm["cache_hits"],
            "warm_cache": warm,
            "cache_entries": len(files),
            "cache_mib": cache_mib,
        }
    record["targets"] = {
        k: {"target_s": v, "met": bool(record[k] <= v)} for k, v in TARGETS.items() if k in record
    }
    return record | {"machine": cold.pop("machine")}


def _table(rows: list[dict]) -> str:
    head = (
        f"{'scenario':11s} {'compile cold [s]':>16s} {'lower/xla':>11s} "
        f"{'warm-cache [s]':>14s} {'start cold/warm [s]':>19s} {'run [ms]':>9s} "
        f"{'steps':>6s} {'f evals':>8s}"
    )
    lines = [head]
    for r in rows:
        c, w = r["cold"], r.get("warm_cache")
        warm = f"{r['warm_cache_compile_s']:14.2f}" if w else f"{'-':>14s}"
        start = f"{c['start_s']:.1f}/" + (f"{w['start_s']:.1f}" if w else "-")
        lines.append(
            f"{r['scenario']:11s} {r['compile_s']:16.2f} "
            f"{c['lower_s']:5.1f}/{c['xla_compile_s']:<5.1f} {warm} {start:>19s} "
            f"{1e3 * r['median_s']:9.3f} {r['solver_steps']:6d} {r.get('vf_evals', '-')!s:>8s}"
        )
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", help=f"default: {' '.join(DEFAULT_SCENARIOS)}")
    parser.add_argument("--repeats", type=int, default=20, help="timed warm flights")
    parser.add_argument("--no-cache-check", action="store_true", help="skip the warm-cache process")
    parser.add_argument(
        "--no-count", action="store_true", help="skip counting vector-field evaluations"
    )
    parser.add_argument(
        "--smoke", action="store_true", help="nesc_06, 3 repeats, evaluations not counted"
    )
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        print(json.dumps(measure_process(**json.loads(args.child))), flush=True)
        return
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    scenarios = args.scenarios or (SMOKE_SCENARIOS if args.smoke else DEFAULT_SCENARIOS)
    known = sorted(p.stem for p in (ROOT / "launchjax" / "data" / "scenarios").glob("*.toml"))
    unknown = [s for s in scenarios if s not in known]
    if unknown:
        parser.error(f"unknown scenario(s) {unknown}; built-in: {', '.join(known)}")
    repeats = min(args.repeats, 3) if args.smoke else args.repeats
    rows = []
    for name in scenarios:
        record = measure(name, repeats, not args.no_cache_check, not (args.no_count or args.smoke))
        print(json.dumps(record), flush=True)  # `_common.emit`'s format, machine from the child
        rows.append(record)
    print()
    print(_table(rows))


if __name__ == "__main__":
    main()
