"""Against SciPy: the launchjax vector field integrated by `scipy.integrate.solve_ivp`, per flight,
versus launchjax's own solve, single and batched: trajectories per second and their ratio.

    python -m benchmarks.scipy_compare [SCENARIO ...] [--batches 16 64 256] [--repeats N]
    python -m benchmarks.scipy_compare --smoke

SciPy side: the state `FlightState` flattened with `jax.flatten_util.ravel_pytree`; the vector
field (`launchjax.vector_field`, phase fixed) `jax.jit`-compiled once and called from SciPy at
every evaluation; the flight integrated piecewise the way `simulate` flies it: pieces split at
the vehicle's jump times (`vehicle.jump_times()`, which `simulate` steps to exactly), each piece
ended by the phase-end condition (lift-off, burnout, separation: `vehicle.phase_end`, then
`vehicle.transition` and the next phase) or by a terminal event of the scenario, outputs on the
scenario's output grid (`t_eval`). Tolerances are the scenario's `Tolerance` as a per-component
absolute `atol` vector with rtol = 100 eps (SciPy's floor): SciPy's step acceptance, the RMS of
error / (atol + rtol |y|), is then launchjax's RMS of error / tolerance.

launchjax side: the scenario's own solver (default Tsit5) and tolerance, one warm flight
(`jax.jit(scenario.simulate)`), and a batch of initial states whose inertial velocity is
dispersed (uniform +- 1 m/s per component) flown two ways, each compiled per batch size:
`jax.vmap` (the flights in lockstep, every one as many steps as the slowest and both sides of
every branch) and `jax.lax.map` (one after another inside one compiled program, each with its
own steps: how a Monte Carlo chunk flies its samples, `MonteCarlo(batching="map")`, the
default). On a CPU the map is the faster (the Falcon 9 ascent at a batch of 256 on the 2-core
VM, twenty-fourth session: 471 flights/s for the map against 350 for the vmap); the ratio's
`best_batched` is the faster of the two.

Fairness: each solver's final state is compared with a reference (launchjax at 1e-3 x the
scenario's tolerance) and with launchjax at the scenario's tolerance, so the speeds are those
of the same answer. Prints one JSON line per measurement and a table per scenario; the issue's
target (>= 100 x the SciPy loop, batched) is reported, not asserted.
"""

from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree
from scipy.integrate import solve_ivp

import launchjax as lj
from benchmarks._common import compile_time, emit, time_calls
from benchmarks.work_precision import evaluations_per_step
from launchjax.cli import builtin_scenarios

DEFAULT_SCENARIOS = ("nesc_06", "falcon9_ft")
DEFAULT_BATCHES = (16, 64, 256)
METHODS = ("RK45", "DOP853")
REFERENCE_SCALE = 1e-3
"""Tolerance of the reference solve, relative to the scenario's."""
VELOCITY_SPREAD = 1.0
"""Half-width [m/s] of the uniform dispersion of each inertial velocity component (batches)."""
TARGET_RATIO = 100.0
_DIRECTION = {True: 1, False: -1, None: 0}  # launchjax event direction -> SciPy's


def tolerance_vector(tol: lj.Tolerance, y0: lj.FlightState) -> np.ndarray:
    """The per-component tolerances of `tol` as a flat vector in `ravel_pytree(y0)` order."""
    tree = lj.FlightState(
        r_i=jnp.full(3, tol.position),
        v_i=jnp.full(3, tol.velocity),
        q_ib=jnp.full(4, tol.attitude),
        w_b=jnp.full(3, tol.rate),
        m=jnp.asarray(tol.mass, dtype=float),
        extra=jax.tree.map(lambda e: jnp.full_like(e, tol.extra), y0.extra),
    )
    return np.asarray(ravel_pytree(tree)[0])


def dispersed_y0(y0: lj.FlightState, n: int, seed: int = 0) -> lj.FlightState:
    """`n` copies of y0 (leading axis), inertial velocity dispersed by +- VELOCITY_SPREAD m/s."""
    rng = np.random.default_rng(seed)
    batch = jax.tree.map(lambda a: jnp.stack([a] * n), y0)
    dv = rng.uniform(-VELOCITY_SPREAD, VELOCITY_SPREAD, size=(n, 3))
    return lj.FlightState(
        r_i=batch.r_i, v_i=batch.v_i + dv, q_ib=batch.q_ib, w_b=batch.w_b, m=batch.m,
        extra=batch.extra,
    )  # fmt: skip


class _Memo:
    """Calls `fn(t, y, *args)` once per (t, y): SciPy asks every event at the same point."""

    def __init__(self, fn):
        self.fn, self.key, self.value = fn, None, None

    def __call__(self, t, y, *args):
        if self.key is None or self.key[0] != t or not np.array_equal(self.key[1], y):
            self.key, self.value = (t, np.array(y)), np.asarray(self.fn(np.float64(t), y, *args))
        return self.value


class SciPyFlight:
    """A scenario's flight as piecewise `solve_ivp` problems over the compiled vector field.

    Args:
        scenario: a `launchjax.Scenario`.
    """

    def __init__(self, scenario: lj.Scenario):
        self.scenario = s = scenario
        vehicle, env = s.vehicle, s.env
        y0, unravel = ravel_pytree(s.y0)
        self.y0 = np.asarray(y0)
        self.unravel = unravel
        self.phased = vehicle.n_phases > 1
        self.terminal = [e for e in s.events if e.terminal]
        self.directions = ([-1] if self.phased else []) + [
            _DIRECTION[e.direction] for e in self.terminal
        ]
        self.atol = tolerance_vector(s.tolerance, s.y0)
        self.rtol = 100 * np.finfo(float).eps
        jumps = np.unique(np.asarray(vehicle.jump_times(), dtype=float))
        self.jumps = [float(j) for j in jumps if s.t0 < j < s.t1]
        self.names = vehicle.phase_event_names()

        def rhs(t, y, phase):
            return ravel_pytree(lj.vector_field(t, unravel(y), (vehicle, env, phase)))[0]

        def conditions(t, y, phase, t_phase, constants):
            state = unravel(y)
            diag = lj.evaluate(t, state, vehicle, env, phase)[1]
            c = []
            if self.phased:
                c.append(vehicle.phase_end(phase, t, state, diag, t_phase, constants))
            c += [e.condition(t, state, diag) for e in self.terminal]
            return jnp.stack([jnp.asarray(x, dtype=float) for x in c])

        def initial_phase(t, y):
            state = unravel(y)
            diag = lj.evaluate(t, state, vehicle, env, 0)[1]
            return vehicle.initial_phase(t, state, diag), vehicle.flight_constants(t, state, diag)

        def transition(phase, t, y):
            phase, state = vehicle.transition(phase, t, unravel(y))
            return phase, ravel_pytree(state)[0]

        t, p = np.float64(s.t0), np.int64(0)
        start = time.perf_counter()
        self._rhs = jax.jit(rhs).lower(t, self.y0, p).compile()
        self._initial_phase = jax.jit(initial_phase).lower(t, self.y0).compile()
        if self.terminal or self.phased:
            constants = jax.eval_shape(initial_phase, t, self.y0)[1]
            self._conditions = jax.jit(conditions).lower(t, self.y0, p, t, constants).compile()
        if self.phased:
            self._transition = jax.jit(transition).lower(p, t, self.y0).compile()
        self.compile_s = time.perf_counter() - start

    def _events(self, phase, t_phase, constants):
        t_phase = np.float64(t_phase)
        cond = _Memo(lambda t, y: self._conditions(t, y, phase, t_phase, constants))
        events = []
        for k, direction in enumerate(self.directions):

            def event(t, y, k=k):
                return cond(t, y)[k]

            event.terminal, event.direction = True, direction
            events.append(event)
        return events

    def fly(self, method: str, y0: np.ndarray | None = None) -> dict:
        """One flight: final time and state, outputs on the grid, RHS evaluations, phase times."""
        s = self.scenario
        t, y = float(s.t0), self.y0 if y0 is None else np.asarray(y0, dtype=float)
        phase, constants = self._initial_phase(np.float64(t), y)
        phase = np.int64(phase)
        t_phase, entered = t, {self.names[p - 1]: t for p in range(1, int(phase) + 1)}
        nfev, pieces, status, outputs = 0, 0, "ok", []
        while t < s.t1:
            b = min([j for j in self.jumps if j > t] + [s.t1])
            grid = s.ts[(s.ts >= t) & (s.ts < b)]
            ph = np.asarray(phase, dtype=np.int64)
            sol = solve_ivp(
                lambda tt, yy, ph=ph: np.asarray(self._rhs(np.float64(tt), yy, ph)),
                (t, b),
                y,
                method=method,
                t_eval=np.append(grid, b),
                rtol=self.rtol,
                atol=self.atol,
                events=self._events(ph, t_phase, constants) if self.directions else None,
            )
            nfev, pieces = nfev + sol.nfev, pieces + 1
            if sol.status == -1:
                status = "solver_failed"
                break
            if sol.status == 1:  # a terminal event: the earliest one
                fired = [(te[0], k) for k, te in enumerate(sol.t_events) if te.size]
                t_ev, k = min(fired)
                y_ev = sol.y_events[k][0]
                outputs.append(sol.y[:, sol.t < t_ev])
                if self.phased and k == 0:
                    nxt, y = self._transition(ph, np.float64(t_ev), y_ev)
                    for p in range(int(phase) + 1, int(nxt) + 1):
                        entered[self.names[p - 1]] = float(t_ev)
                    t, phase, t_phase, y = float(t_ev), np.int64(nxt), float(t_ev), np.asarray(y)
                    continue
                t, y, status = float(t_ev), y_ev, "event"
                break
            outputs.append(sol.y if b >= s.t1 else sol.y[:, :-1])  # b: the next piece's start
            t, y = b, sol.y[:, -1]
        return {
            "t_final": t,
            "y_final": y,
            "outputs": np.concatenate(outputs, axis=1) if outputs else None,
            "nfev": nfev,
            "pieces": pieces,
            "status": status,
            "phase_times": entered,
        }


def _distance(a: lj.FlightState, b: lj.FlightState) -> dict:
    return {
        "r_m": float(jnp.linalg.norm(a.r_i - b.r_i)),
        "v_m_s": float(jnp.linalg.norm(a.v_i - b.v_i)),
        "m_kg": float(jnp.abs(a.m - b.m)),
    }


def _phase_times(traj, names) -> dict:
    return {n: float(traj.events[n].t) for n in names if bool(traj.events[n].occurred)}


def measure(name: str, batches, repeats: int) -> list[dict]:
    """Every measurement of one scenario (launchjax single, SciPy RK45/DOP853, launchjax
    vmapped per batch size) and the ratios."""
    s = lj.load_scenario(builtin_scenarios()[name])
    base = {"scenario": name, "solver": s.solver, "tolerance_scale_vs_default": _scale(s)}
    single, traj, ref = _launchjax_single(s, repeats)
    rows = [base | single]
    flight = SciPyFlight(s)
    rows += [base | _scipy(flight, method, repeats, traj, ref) for method in METHODS]
    batched = {
        "vmap": jax.jit(jax.vmap(lambda y0: s.simulate(y0))),
        "map": jax.jit(lambda ys: jax.lax.map(s.simulate, ys)),
    }
    for batching, fn in batched.items():
        rows += [base | _launchjax_batch(s, fn, batch, repeats, batching) for batch in batches]
    rows.append(_ratios(name, rows))
    return rows


def _launchjax_single(s, repeats: int):
    """One warm flight (record), its trajectory, and the reference trajectory."""
    tol_args = jax.tree.map(jnp.asarray, s.tolerance)  # traced: one program for both tolerances
    single = jax.jit(lambda y0, tol: s.simulate(y0, tolerance=tol))
    t_compile, single_c = compile_time(single, s.y0, tol_args)
    ref = single_c(s.y0, jax.tree.map(lambda x: x * REFERENCE_SCALE, tol_args))
    traj = single_c(s.y0, tol_args)
    timing = time_calls(single_c, s.y0, tol_args, repeats=repeats)
    names = s.vehicle.phase_event_names()
    record = {
        "what": "scipy_compare_launchjax_single",
        "n": 1,
        "compile_s": t_compile,
        **timing,
        "trajectories_per_s": 1.0 / timing["median_s"],
        "solver_steps": int(traj.num_steps),
        "rhs_evals_est": int(traj.num_steps) * evaluations_per_step(s.solver),
        "status": traj.status_name(),
        "t_final": float(traj.t_final),
        "error_vs_reference": _distance(traj.y_final, ref.y_final),
        "phase_times": _phase_times(traj, names),
        "reference": {
            "tolerance_scale": REFERENCE_SCALE,
            "solver_steps": int(ref.num_steps),
            "status": ref.status_name(),
            "phase_times": _phase_times(ref, names),
        },
    }
    return record, traj, ref


def _scipy(flight: SciPyFlight, method: str, repeats: int, traj, ref) -> dict:
    """`repeats` SciPy flights after one warm-up; compared with launchjax and the reference."""
    out = flight.fly(method)  # warm-up (first calls of the compiled functions)
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = flight.fly(method)
        samples.append(time.perf_counter() - start)
    y_final = flight.unravel(jnp.asarray(out["y_final"]))
    med = statistics.median(samples)
    return {
        "what": "scipy_compare_scipy",
        "method": method,
        "n": 1,
        "compile_s": flight.compile_s,
        "median_s": med,
        "min_s": min(samples),
        "max_s": max(samples),
        "repeats": repeats,
        "trajectories_per_s": 1.0 / med,
        "rhs_evals": int(out["nfev"]),
        "pieces": int(out["pieces"]),
        "outputs": 0 if out["outputs"] is None else int(out["outputs"].shape[1]),
        "output_grid": int(len(flight.scenario.ts)),
        "status": out["status"],
        "t_final": out["t_final"],
        "error_vs_reference": _distance(y_final, ref.y_final),
        "difference_vs_launchjax": _distance(y_final, traj.y_final),
        "phase_times": out["phase_times"],
        "rtol": flight.rtol,
    }


def _launchjax_batch(s, batched, batch: int, repeats: int, batching: str) -> dict:
    """One batch of `batch` dispersed flights by `batched` (a `vmap` or a `lax.map` of the
    flight, `batching`), compiled for its size."""
    ys = dispersed_y0(s.y0, batch)
    t_compile, batched_c = compile_time(batched, ys)
    trajs = batched_c(ys)
    timing = time_calls(batched_c, ys, repeats=repeats)
    steps_max = int(jnp.max(trajs.num_steps))
    return {
        "what": f"scipy_compare_launchjax_{batching}",
        "batching": batching,
        "n": batch,
        "batch": batch,
        "compile_s": t_compile,
        **timing,
        "trajectories_per_s": batch / timing["median_s"],
        "solver_steps_mean": float(jnp.mean(trajs.num_steps)),
        "solver_steps_max": steps_max,
        "rhs_evals_est_max": steps_max * evaluations_per_step(s.solver),
        "ok": int(jnp.sum(trajs.ok)),
    }


def _scale(s) -> float:
    return float(s.tolerance.position / lj.Tolerance().position)


def _ratios(name: str, rows: list[dict]) -> dict:
    scipy = {r["method"]: r["trajectories_per_s"] for r in rows if r["what"].endswith("scipy")}
    single = next(r for r in rows if r["what"].endswith("single"))["trajectories_per_s"]
    batched = {
        f"{r['batching']}_{r['batch']}": r["trajectories_per_s"] for r in rows if "batching" in r
    }
    best = max(batched.values(), default=single)
    ratios = {
        m: {
            "single": single / per_s,
            **{key: v / per_s for key, v in batched.items()},
            "best_batched": best / per_s,
        }
        for m, per_s in scipy.items()
    }
    worst = min(r["best_batched"] for r in ratios.values())
    return {
        "what": "scipy_compare_ratio",
        "scenario": name,
        "n": len(rows),
        "scipy_trajectories_per_s": scipy,
        "launchjax_single_trajectories_per_s": single,
        "launchjax_batched_trajectories_per_s": batched,
        "best_batched": max(batched, key=batched.get, default=None),
        "ratios": ratios,
        "target_ratio": TARGET_RATIO,
        "target_met": bool(worst >= TARGET_RATIO),
    }


def _table(rows: list[dict]) -> str:
    head = (
        f"{'scenario':11s} {'what':20s} {'n':>5s} {'compile [s]':>11s} {'run [ms]':>10s} "
        f"{'traj/s':>9s} {'steps':>6s} {'RHS evals':>10s} {'|dr| ref [m]':>12s} "
        f"{'|dv| ref [m/s]':>14s}"
    )
    lines = [head]
    for r in rows:
        if r["what"].endswith("ratio"):
            continue
        if r["what"].endswith("scipy"):
            label, steps, evals = f"scipy {r['method']}", "", f"{r['rhs_evals']}"
        elif r["what"].endswith("single"):
            label, steps = f"launchjax {r['solver']}", r["solver_steps"]
            evals = f"~{r['rhs_evals_est']}"
        else:
            label, steps = f"launchjax {r['batching']} {r['solver']}", r["solver_steps_max"]
            evals = f"~{r['rhs_evals_est_max']}"
        err = r.get("error_vs_reference", {})
        lines.append(
            f"{r['scenario']:11s} {label:20s} {r['n']:5d} {r['compile_s']:11.2f} "
            f"{1e3 * r['median_s']:10.2f} {r['trajectories_per_s']:9.1f} {steps!s:>6s} "
            f"{evals:>10s} {err.get('r_m', float('nan')):12.3e} "
            f"{err.get('v_m_s', float('nan')):14.3e}"
        )
    lines.append(
        "steps, RHS evals: batched rows give the slowest sample; ~ steps x new stages per step"
    )
    for r in rows:
        if r["what"].endswith("ratio"):
            for method, ratio in r["ratios"].items():
                parts = ", ".join(f"{k} {v:.1f}x" for k, v in ratio.items())
                lines.append(f"{r['scenario']}: launchjax vs scipy {method}: {parts}")
            lines.append(
                f"{r['scenario']}: target >= {r['target_ratio']:.0f}x batched vs the SciPy loop: "
                f"{'met' if r['target_met'] else 'not met'}"
            )
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="*", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--batches", type=int, nargs="+", default=list(DEFAULT_BATCHES))
    parser.add_argument("--repeats", type=int, default=3, help="timed flights per measurement")
    parser.add_argument("--smoke", action="store_true", help="nesc_06, batch 4, one repeat")
    args = parser.parse_args(argv)
    if min([*args.batches, args.repeats]) < 1:
        parser.error("batch sizes and --repeats must be >= 1")
    scenarios, batches, repeats = args.scenarios, args.batches, args.repeats
    if args.smoke:
        scenarios, batches, repeats = ["nesc_06"], [4], 1
    rows = []
    for name in scenarios:
        for record in measure(name, batches, repeats):
            emit(record)
            rows.append(record)
    print()
    print(_table(rows))


if __name__ == "__main__":
    main()
