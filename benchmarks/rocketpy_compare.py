"""Against RocketPy on a shared case: agreement, then per-flight time and Monte Carlo rate.

    python -m benchmarks.rocketpy_compare [--rocketpy-flights N] [--rocketpy-samples K]
                                          [--chunks 256 1024] [--repeats R]
    python -m benchmarks.rocketpy_compare --smoke

The case is `rocketpy_shared` (built-in scenario, made by `tools/export_rocketpy_case.py`,
whose `CASE` also builds the RocketPy rocket): a Calisto-like rocket, the LJ-M1650 .eng motor,
a 5.2 m rail at 85 deg, to apogee, no wind, standard atmosphere.

1. Agreement: apogee (above sea level), apogee time, maximum speed and rail-exit speed of one
   nominal flight in both, with their differences.
2. RocketPy per flight: `Flight(...)` of the prebuilt rocket and environment (LSODA, its
   defaults, terminate_on_apogee), median of N runs.
3. RocketPy serial Monte Carlo: K dispersed flights one after another, each building its
   dispersed `Rocket` (the motor and environment reused) and flying it; flights per second.
   The draws are launchjax's samples 0..K-1, so both tools fly the same K rockets and their
   apogees are compared sample by sample.
4. launchjax single flight: `jax.jit(scenario.simulate)`, compile timed apart, warm median.
5. launchjax Monte Carlo: `MonteCarlo` over the scenario with the same dispersions (dry mass
   2 %, drag 5 %, 1 sigma, relative), one compiled chunk, timed `run_indices` over a
   chunk after a first untimed one; flights per second.
Ratios: RocketPy's time per flight over launchjax's (single warm flight, and Monte Carlo
throughput). The issue's target (>= 1000 x RocketPy's per-flight rate) is reported, not
asserted. One JSON line per measurement, then a table.
"""

from __future__ import annotations

import argparse
import importlib.util
import pathlib
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import launchjax as lj
from benchmarks._common import compile_time, emit, time_calls
from launchjax.cli import builtin_scenarios

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCENARIO = "rocketpy_shared"
TARGET_RATIO = 1000.0
DISPERSIONS = lj.DispersionSet(
    [
        lj.Dispersion("dry_mass", "vehicle.dry_mass", lj.Normal(0.02), mode="relative"),
        lj.Dispersion("drag", "vehicle.aero.drag_scale", lj.Normal(0.05), mode="relative"),
    ]
)


def load_case():
    """The `tools/export_rocketpy_case.py` module (the RocketPy side of the case)."""
    path = ROOT / "tools" / "export_rocketpy_case.py"
    spec = importlib.util.spec_from_file_location("export_rocketpy_case", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def launchjax_outcomes(traj, env) -> dict:
    """Apogee (geodetic height [m]) and time [s], max speed [m/s] and rail-exit speed [m/s]."""
    apogee = traj.events["apogee"]
    height = env.geodetic(apogee.t, apogee.state.r_i)[2]
    rail = traj.events["rail_exit"].state
    v_rel = rail.v_i - jnp.cross(env.omega_i(), rail.r_i)
    t_peak, v_peak = traj.peak("speed_earth_m_s")
    return {
        "apogee_m": float(height),
        "apogee_time_s": float(apogee.t),
        "max_speed_m_s": float(v_peak),
        "max_speed_time_s": float(t_peak),
        "rail_exit_speed_m_s": float(jnp.linalg.norm(v_rel)),
        "rail_exit_time_s": float(traj.events["rail_exit"].t),
    }


def rocketpy_outcomes(flight) -> dict:
    return {
        "apogee_m": float(flight.apogee),
        "apogee_time_s": float(flight.apogee_time),
        "max_speed_m_s": float(flight.max_speed),
        "max_speed_time_s": float(flight.max_speed_time),
        "rail_exit_speed_m_s": float(flight.out_of_rail_velocity),
        "rail_exit_time_s": float(flight.out_of_rail_time),
    }


def time_rocketpy_flights(case, n: int) -> tuple[dict, object]:
    """Wall time of `n` RocketPy flights of the prebuilt case, and the last flight."""
    from rocketpy import Flight

    env, rocket, kwargs = case.build_rocketpy()
    samples = []
    for _ in range(n):
        start = time.perf_counter()
        flight = Flight(rocket=rocket, environment=env, **kwargs)
        samples.append(time.perf_counter() - start)
    timing = {
        "median_s": statistics.median(samples),
        "min_s": min(samples),
        "max_s": max(samples),
        "repeats": n,
    }
    return timing, flight


def rocketpy_montecarlo(case, draws: dict) -> tuple[float, np.ndarray, np.ndarray]:
    """(seconds, apogees [m], apogee times [s]) of RocketPy flying the dispersed rockets."""
    from rocketpy import Flight

    env, motor, kwargs = case.build_environment(), case.build_motor(), case.flight_kwargs()
    apogees, times = [], []
    start = time.perf_counter()
    for dm, dd in zip(draws["disp.dry_mass"], draws["disp.drag"]):
        rocket = case.build_rocket(motor=motor, mass_factor=1 + dm, drag_factor=1 + dd)
        flight = Flight(rocket=rocket, environment=env, **kwargs)
        apogees.append(flight.apogee)
        times.append(flight.apogee_time)
    return time.perf_counter() - start, np.array(apogees), np.array(times)


def measure_launchjax_flight(scenario, repeats: int) -> tuple[dict, object]:
    run = jax.jit(scenario.simulate)
    t_compile, compiled = compile_time(run, scenario.y0)
    traj = compiled(scenario.y0)
    timing = time_calls(compiled, scenario.y0, repeats=repeats)
    record = {
        "what": "launchjax_flight",
        "scenario": SCENARIO,
        "n": 1,
        "compile_s": t_compile,
        **timing,
        "solver_steps": int(traj.num_steps),
        "status": traj.status_name(),
    }
    return record, traj


def measure_launchjax_montecarlo(scenario, chunk: int, repeats: int) -> tuple[dict, dict]:
    mc = lj.MonteCarlo.from_scenario(scenario, DISPERSIONS, output_step=1.0, seed=0)
    indices = np.arange(chunk)
    mc.compiled(chunk)
    cols = mc.run_indices(indices, chunk)
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        mc.run_indices(indices, chunk)
        samples.append(time.perf_counter() - start)
    median = statistics.median(samples)
    record = {
        "what": "launchjax_montecarlo",
        "scenario": SCENARIO,
        "n": chunk,
        "chunk": chunk,
        "batching": mc.batching,
        "compile_s": mc.compile_seconds[chunk],
        "median_s": median,
        "min_s": min(samples),
        "max_s": max(samples),
        "repeats": repeats,
        "flights_per_s": chunk / median,
        "ok": int(np.sum(cols["status"] == 0)),
        "solver_steps_mean": float(np.mean(cols["solver_steps"])),
        "solver_steps_max": float(np.max(cols["solver_steps"])),
    }
    return record, cols


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rocketpy-flights", type=int, default=5)
    parser.add_argument("--rocketpy-samples", type=int, default=20)
    parser.add_argument("--chunks", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--smoke", action="store_true", help="1 RocketPy flight, 2 samples, chunk 2"
    )
    args = parser.parse_args(argv)
    if args.smoke:
        args.rocketpy_flights, args.rocketpy_samples, args.chunks, args.repeats = 1, 2, [2], 1
    try:
        import rocketpy  # noqa: F401
    except ImportError:
        sys.exit("rocketpy_compare needs RocketPy: pip install rocketpy (the bench extra)")
    case = load_case()
    scenario = lj.load_scenario(builtin_scenarios()[SCENARIO])

    rp_timing, rp_flight = time_rocketpy_flights(case, args.rocketpy_flights)
    lj_record, traj = measure_launchjax_flight(scenario, max(args.repeats, 5))
    ours, theirs = launchjax_outcomes(traj, scenario.env), rocketpy_outcomes(rp_flight)
    emit(
        {
            "what": "rocketpy_agreement",
            "scenario": SCENARIO,
            "n": 1,
            "launchjax": ours,
            "rocketpy": theirs,
            "difference": {k: ours[k] - theirs[k] for k in ours},
            "relative_difference": {k: ours[k] / theirs[k] - 1 for k in ours},
        }
    )
    emit({"what": "rocketpy_flight", "scenario": SCENARIO, "n": 1, **rp_timing})
    emit(lj_record)

    mc_records = []
    for chunk in args.chunks:
        record, cols = measure_launchjax_montecarlo(scenario, chunk, args.repeats)
        emit(record)
        mc_records.append(record)
    k = min(args.rocketpy_samples, len(cols["index"]))
    draws = {key: cols[key][:k] for key in ("disp.dry_mass", "disp.drag")}
    rp_seconds, rp_apogees, rp_times = rocketpy_montecarlo(case, draws)
    lj_apogees = cols["cutoff_altitude_m"][:k]
    emit(
        {
            "what": "rocketpy_montecarlo",
            "scenario": SCENARIO,
            "n": k,
            "median_s": rp_seconds,
            "flights_per_s": k / rp_seconds,
            "apogee_max_abs_difference_m": float(np.max(np.abs(lj_apogees - rp_apogees))),
            "apogee_time_max_abs_difference_s": float(
                np.max(np.abs(cols["cutoff_time_s"][:k] - rp_times))
            ),
        }
    )
    best = max(mc_records, key=lambda r: r["flights_per_s"])
    rp_rate = k / rp_seconds
    ratios = {
        "single_flight": rp_timing["median_s"] / lj_record["median_s"],
        "montecarlo": best["flights_per_s"] / rp_rate,
        "montecarlo_vs_rocketpy_single_flight": best["flights_per_s"] * rp_timing["median_s"],
    }
    emit(
        {
            "what": "rocketpy_ratio",
            "scenario": SCENARIO,
            "n": best["chunk"],
            **ratios,
            "target": TARGET_RATIO,
        }
    )
    _print_table(ours, theirs, rp_timing, rp_rate, k, lj_record, mc_records, ratios)


def _print_table(ours, theirs, rp_timing, rp_rate, k, lj_record, mc_records, ratios) -> None:
    print(f"\n{'quantity':24s} {'launchjax':>12s} {'RocketPy':>12s} {'diff':>10s} {'rel':>9s}")
    for key in ("apogee_m", "apogee_time_s", "max_speed_m_s", "rail_exit_speed_m_s"):
        a, b = ours[key], theirs[key]
        print(f"{key:24s} {a:12.4f} {b:12.4f} {a - b:10.4f} {100 * (a / b - 1):8.4f}%")
    print(f"\n{'cost':44s} {'value':>14s}")
    print(f"{'RocketPy flight, median [s]':44s} {rp_timing['median_s']:14.3f}")
    print(f"{f'RocketPy serial Monte Carlo ({k} flights) [1/s]':44s} {rp_rate:14.2f}")
    print(f"{'launchjax compile (one flight) [s]':44s} {lj_record['compile_s']:14.1f}")
    print(f"{'launchjax warm flight, median [ms]':44s} {1e3 * lj_record['median_s']:14.2f}")
    for r in mc_records:
        label = f"launchjax Monte Carlo, chunk {r['chunk']} [1/s]"
        print(f"{label:44s} {r['flights_per_s']:14.1f}  (compile {r['compile_s']:.1f} s)")
    print(f"{'ratio, single warm flight':44s} {ratios['single_flight']:14.0f} x")
    print(f"{'ratio, Monte Carlo throughput':44s} {ratios['montecarlo']:14.0f} x")
    print(f"(target {TARGET_RATIO:.0f} x RocketPy's per-flight rate: reported, not asserted)")


if __name__ == "__main__":
    main()
