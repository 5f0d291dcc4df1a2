"""Work-precision: accuracy vs tolerance and cost per solver, to pick a solver and tolerance.

    python -m benchmarks.work_precision [SCENARIO ...] [--solvers tsit5 dopri5 dopri8 bosh3]
        [--scales 1e-2 1e-1 1 10 100 1000] [--reference-scale 1e-4] [--repeats N] [--plot PNG]
    python -m benchmarks.work_precision --smoke

For each scenario (default NESC case 06 and the closed-loop Falcon 9 ascent), solver and
tolerance scale k (the tolerances are k x `Tolerance()`, the library default; each scenario's
own scale is `scenario_scale`): the final position and velocity error [m, m/s] at t1, for
launch vehicles the burnout time and altitude error, against a reference flown with Dopri8 at
`--reference-scale` x the default; the solver steps (accepted + rejected) and the warm run time
(median of `--repeats`). The tolerance is a traced argument, so each solver compiles once per
scenario (`compile_s`). The reference's own error is estimated by the same flight at 10 x its
tolerance (`reference_check`). One JSON line per point, a table, and with `--plot PATH` (and
matplotlib installed) a PNG: error vs run time and vs vector-field evaluations, one line per
solver.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

import launchjax as lj
from benchmarks._common import compile_time, emit, time_calls
from launchjax.cli import builtin_scenarios

DEFAULT_SCENARIOS = ("nesc_06", "falcon9_ft")
DEFAULT_SOLVERS = ("tsit5", "dopri5", "dopri8", "bosh3")
DEFAULT_SCALES = (1e-2, 1e-1, 1.0, 10.0, 100.0, 1000.0)
REFERENCE_SOLVER = "dopri8"
DEFAULT_REFERENCE_SCALE = 1e-4


def evaluations_per_step(solver: str) -> int:
    """New vector-field evaluations per step attempt of a `simulate` solver, from its Butcher
    tableau (first-same-as-last solvers reuse the last stage of the previous step)."""
    tableau = lj.SOLVERS[solver]().tableau
    stages = len(tableau.a_lower) + 1
    return stages - 1 if tableau.fsal else stages


def _tolerance(scale: float) -> lj.Tolerance:
    """k x the default tolerances, as arrays (traced by jit: no recompilation per k)."""
    return jax.tree.map(lambda x: jnp.asarray(x * scale, dtype=float), lj.Tolerance())


def _altitude(env, t, y) -> float:
    return float(env.geodetic(t, y.r_i)[2])


def errors(traj, ref, env) -> dict:
    """Final-state and phase-event errors of `traj` w.r.t. the reference `ref`."""
    out = {
        "error_r_m": float(jnp.linalg.norm(traj.y_final.r_i - ref.y_final.r_i)),
        "error_v_m_s": float(jnp.linalg.norm(traj.y_final.v_i - ref.y_final.v_i)),
        "error_t_final_s": float(jnp.abs(traj.t_final - ref.t_final)),
    }
    for name in traj.vehicle.phase_event_names():
        if name.startswith("burnout") and bool(ref.events[name].occurred):
            a, b = traj.events[name], ref.events[name]
            out[f"error_{name}_t_s"] = float(jnp.abs(a.t - b.t))
            out[f"error_{name}_altitude_m"] = abs(
                _altitude(env, a.t, a.state) - _altitude(env, b.t, b.state)
            )
    return out


def measure(name: str, solvers, scales, ref_scale: float, repeats: int) -> list[dict]:
    """The work-precision points of one scenario, the reference record first."""
    s = lj.load_scenario(builtin_scenarios()[name])
    scenario_scale = float(s.tolerance.position / lj.Tolerance().position)
    programs, compile_s = {}, {}
    for solver in dict.fromkeys([REFERENCE_SOLVER, *solvers]):
        fn = jax.jit(lambda y0, tol, solver=solver: s.simulate(y0, tolerance=tol, solver=solver))
        compile_s[solver], programs[solver] = compile_time(fn, s.y0, _tolerance(1.0))
    ref_fn = programs[REFERENCE_SOLVER]
    ref = ref_fn(s.y0, _tolerance(ref_scale))
    check = ref_fn(s.y0, _tolerance(10 * ref_scale))
    ref_timing = time_calls(ref_fn, s.y0, _tolerance(ref_scale), repeats=1)
    base = {"scenario": name, "scenario_scale": scenario_scale, "n": 1}
    rows = [
        base
        | {
            "what": "work_precision_reference",
            "solver": REFERENCE_SOLVER,
            "tolerance_scale": ref_scale,
            "compile_s": compile_s[REFERENCE_SOLVER],
            **ref_timing,
            "solver_steps": int(ref.num_steps),
            "status": ref.status_name(),
            "reference_check": {"tolerance_scale": 10 * ref_scale, **errors(check, ref, s.env)},
        }
    ]
    for solver in solvers:
        fn = programs[solver]
        for scale in scales:
            tol = _tolerance(scale)
            traj = fn(s.y0, tol)
            timing = time_calls(fn, s.y0, tol, repeats=repeats)
            rows.append(
                base
                | {
                    "what": "work_precision",
                    "solver": solver,
                    "tolerance_scale": scale,
                    "compile_s": compile_s[solver],
                    **timing,
                    "solver_steps": int(traj.num_steps),
                    "rhs_evals_est": int(traj.num_steps) * evaluations_per_step(solver),
                    "status": traj.status_name(),
                    **errors(traj, ref, s.env),
                }
            )
    return rows


def _table(rows: list[dict]) -> str:
    head = (
        f"{'scenario':11s} {'solver':7s} {'scale':>7s} {'steps':>6s} {'run [ms]':>9s} "
        f"{'|dr| [m]':>10s} {'|dv| [m/s]':>10s} {'burnout dh [m]':>14s} {'status':>9s}"
    )
    lines = [head]
    for r in rows:
        solver = r["solver"] + ("*" if r["what"] == "work_precision_reference" else "")
        alt = next((v for k, v in r.items() if k.endswith("_altitude_m")), None)
        lines.append(
            f"{r['scenario']:11s} {solver:7s} {r['tolerance_scale']:7.0e} {r['solver_steps']:6d} "
            f"{1e3 * r['median_s']:9.2f} {r.get('error_r_m', 0.0):10.2e} "
            f"{r.get('error_v_m_s', 0.0):10.2e} "
            f"{'' if alt is None else f'{alt:.2e}':>14s} {r['status']:>9s}"
        )
    lines.append("* reference (errors are measured against it; its own: reference_check)")
    for r in rows:
        if r["what"] == "work_precision_reference":
            c = r["reference_check"]
            lines.append(
                f"{r['scenario']}: reference vs itself at {c['tolerance_scale']:.0e}: "
                f"|dr| {c['error_r_m']:.2e} m, |dv| {c['error_v_m_s']:.2e} m/s "
                f"(scenario's own scale: {r['scenario_scale']:g})"
            )
    return "\n".join(lines)


def plot(rows: list[dict], path: str) -> bool:
    """Work-precision PNG (error of the final position vs run time and vs evaluations)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import NullFormatter
    except ImportError:
        print("matplotlib is not installed: no plot")
        return False
    points = [r for r in rows if r["what"] == "work_precision" and r["status"] in ("ok", "event")]
    scenarios = list(dict.fromkeys(r["scenario"] for r in points))
    fig, axes = plt.subplots(2, len(scenarios), figsize=(5.5 * len(scenarios), 8), squeeze=False)
    for j, name in enumerate(scenarios):
        for solver in dict.fromkeys(r["solver"] for r in points):
            sel = [r for r in points if r["scenario"] == name and r["solver"] == solver]
            err = np.maximum([r["error_r_m"] for r in sel], 1e-12)
            for i, x in enumerate(
                ([1e3 * r["median_s"] for r in sel], [r["rhs_evals_est"] for r in sel])
            ):
                axes[i, j].loglog(x, err, "o-", label=solver)
                for xi, ei, r in zip(x, err, sel):
                    axes[i, j].annotate(f"{r['tolerance_scale']:g}", (xi, ei), fontsize=6)
        axes[0, j].set_title(f"{name} (labels: tolerance x default)")
        axes[0, j].set_xlabel("warm run time [ms]")
        axes[1, j].set_xlabel("vector-field evaluations (steps x new stages per step)")
        for i in range(2):
            axes[i, j].set_ylabel("final position error [m]")
            axes[i, j].grid(True, which="both", alpha=0.3)
            axes[i, j].xaxis.set_minor_formatter(NullFormatter())
            axes[i, j].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    print(f"plot written to {path}")
    return True


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--solvers", nargs="+", default=list(DEFAULT_SOLVERS))
    parser.add_argument("--scales", type=float, nargs="+", default=list(DEFAULT_SCALES))
    parser.add_argument("--reference-scale", type=float, default=DEFAULT_REFERENCE_SCALE)
    parser.add_argument("--repeats", type=int, default=3, help="warm runs per point")
    parser.add_argument("--plot", metavar="PNG", help="write the work-precision plot there")
    parser.add_argument("--smoke", action="store_true", help="nesc_06, tsit5, scales 1 and 100")
    args = parser.parse_args(argv)
    unknown = set(args.solvers) - (set(lj.SOLVERS) - {"euler", "heun"})
    if unknown:
        parser.error(f"unknown or fixed-step solvers {sorted(unknown)}")
    if min([*args.scales, args.reference_scale, args.repeats]) <= 0:
        parser.error("--scales, --reference-scale and --repeats must be > 0")
    scenarios, solvers, scales, repeats = args.scenarios, args.solvers, args.scales, args.repeats
    if args.smoke:
        scenarios, solvers, scales, repeats = ["nesc_06"], ["tsit5"], [1.0, 100.0], 1
    rows = []
    for name in scenarios:
        for record in measure(name, solvers, scales, args.reference_scale, repeats):
            emit(record)
            rows.append(record)
    print()
    print(_table(rows))
    if args.plot:
        plot(rows, args.plot)


if __name__ == "__main__":
    main()
