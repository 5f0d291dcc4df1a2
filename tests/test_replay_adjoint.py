"""`ReplayAdjoint`: reverse mode through the accepted steps, replayed from their saved stages.

The reference is diffrax's own reverse mode (`RecursiveCheckpointAdjoint`) of the same
solve: both differentiate the same steps (the steps' times have no derivative in either), so
they agree to round-off, whatever the solver, the events, the output times, a fixed step,
a batch. Finite differences and closed forms check that derivative itself
(`tests/test_simulate_batch_grad.py`; through the tuner, which flies this adjoint in reverse
mode: `tests/test_tuning.py`, `tests/test_tuning_falcon.py`).

The case is the point-like projectile of `tests/test_simulate_batch_grad.py` (drag, flat
Earth, exponential atmosphere) and, for the jump times, a launch vehicle's segments and
events, the Falcon 9 ascent's first 20 s (a pitch kick from 8 to 18 s).
"""

from __future__ import annotations

import functools
import os
import pathlib
import subprocess
import sys

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax  # noqa: F401  (turns on float64)
from launchjax.aero import ConstantDrag
from launchjax.atmosphere import ExponentialAtmosphere
from launchjax.cli import builtin_scenarios
from launchjax.environment import Environment
from launchjax.events import Apogee, GroundImpact
from launchjax.initial import initial_state
from launchjax.scenario import load_scenario
from launchjax.simulate import ReplayAdjoint, Tolerance, simulate
from launchjax.vehicle import RigidBody

G = 9.80665
ENV = Environment.flat(G, atmosphere=ExponentialAtmosphere())
MASS = 5.0
CHECKPOINTED = diffrax.RecursiveCheckpointAdjoint()


def _projectile(p, adjoint, **kwargs):
    """Outputs of a launch at p = (v_north, v_up [m/s], C_D, an output time [s], t1 [s]):
    the states at the output times, the events' times and states, the final state."""
    v_n, v_up, cd, t_out, t1 = p[0], p[1], p[2], p[3], p[4]
    vehicle = RigidBody(MASS, [0.1, 0.2, 0.2], ConstantDrag(cd, 0.01))
    y0 = initial_state(
        ENV,
        latitude=0.0,
        longitude=0.0,
        altitude=0.0,
        mass=MASS,
        velocity_ned=jnp.stack([v_n, 0.0, -v_up]),
        body_rates=(0.3, 0.1, 0.0),
    )
    ts = jnp.stack([0.0, 1.3, t_out, t_out, 8.0, t1])
    traj = simulate(vehicle, ENV, y0, t1=t1, ts=ts, adjoint=adjoint, **kwargs)
    picked = [traj.ys.r_i, traj.ys.v_i, traj.ys.q_ib, traj.ys.w_b]
    for record in traj.events.values():
        picked += [record.t, record.state.r_i, record.state.v_i]
    picked += [traj.y_final.r_i, traj.y_final.v_i, traj.t_final]
    return jnp.concatenate([jnp.ravel(jnp.where(jnp.isfinite(x), x, 0.0)) for x in picked])


P0 = jnp.array([40.0, 60.0, 0.4, 5.5, 9.5])  # apogee at 5.7 s, impact at 11.6 s


CASES = {
    # Tsit5 and the events: the apogee mid-flight, the impact past t1 (no impact).
    "tsit5": dict(events=(Apogee(), GroundImpact())),
    # Tsit5, the impact within the flight: its step ends at the event's interpolated state.
    "impact": dict(events=(GroundImpact(),), tolerance=Tolerance().scaled(10.0)),
    "bosh3-fixed": dict(events=(Apogee(),), solver="bosh3", dt=0.05),  # fixed steps
    "euler": dict(events=(), solver="euler", dt=0.01),  # no tableau: diffrax's own step, transposed
}
"""`_projectile`'s options per case."""


@functools.cache
def _jacobian(adjoint, case: str):
    """The compiled Jacobian of `_projectile` for one adjoint and case (of `CASES`): compiled
    once in a test session (two tests use the checkpointed "tsit5" one)."""
    return jax.jit(jax.jacrev(lambda p: _projectile(p, adjoint, **CASES[case])))


def _both(p, case: str):
    """(replayed, checkpointed) Jacobians of `_projectile` at p."""
    return tuple(np.asarray(_jacobian(a, case)(p)) for a in (ReplayAdjoint(), CHECKPOINTED))


def _assert_same(replayed, checkpointed, rtol, loose=None):
    """Equal to rtol of each output's largest derivative (rows that are zero to round-off:
    of 1e-6 of the parameter's largest); `loose`: {column: rtol} for parameters whose
    derivative the two compute differently."""
    assert np.all(np.isfinite(replayed))
    assert np.all(np.any(checkpointed != 0, axis=0))  # every parameter moves something
    mag = np.abs(checkpointed)
    scale = np.maximum(mag.max(axis=1, keepdims=True), 1e-6 * mag.max(axis=0, keepdims=True))
    tol = np.full(checkpointed.shape[1], rtol)
    for column, value in (loose or {}).items():
        tol[column] = value
    excess = np.abs(replayed - checkpointed) / scale / tol
    assert np.max(excess) <= 1.0, np.unravel_index(np.argmax(excess), excess.shape)


@pytest.mark.parametrize("case", CASES)
def test_replayed_gradient_is_the_checkpointed_one(case):
    impact = case == "impact"
    p = P0.at[4].set(20.0) if impact else P0
    replayed, checkpointed = _both(p, case)
    if impact or "dt" in CASES[case]:
        # The impact ends the flight before t1: t1 moves nothing. With a fixed step the last
        # step is cut to end at t1, and diffrax differentiates that cut (and gives the
        # states before it derivatives w.r.t. t1 too, ~1e-5, which finite differences of a
        # fixed-step flight cannot settle); the replay gives the flow's own, f(t1, y(t1)) at
        # the end and 0 before it. Not compared.
        replayed, checkpointed = replayed[:, :4], checkpointed[:, :4]
    # Measured: <= 1.6e-11 of each output's largest derivative.
    _assert_same(replayed, checkpointed, rtol=1e-10)


def test_replayed_gradients_of_a_vmapped_batch_are_each_flights():
    """A batch of launches of different drag, one of them NaN (flagged and never
    integrated), differentiated together: each row is that flight's own gradient."""
    cds = jnp.array([0.2, 0.4, jnp.nan, 0.8])

    def loss(cd, adjoint):
        out = _projectile(P0.at[2].set(cd), adjoint, events=(Apogee(),))
        return jnp.sum(out[:30] ** 2) * 1e-4

    batched = jax.jit(jax.vmap(jax.grad(lambda cd: loss(cd, ReplayAdjoint()))))(cds)
    single = jax.jit(jax.grad(lambda cd: loss(cd, ReplayAdjoint())))
    for i, cd in enumerate(np.asarray(cds)):
        if np.isnan(cd):
            assert np.isnan(batched[i]) or batched[i] == 0.0
            continue
        assert float(batched[i]) == pytest.approx(float(single(cd)), rel=1e-11)
    reference = jax.jit(jax.grad(lambda cd: loss(cd, CHECKPOINTED)))(0.4)
    assert float(batched[1]) == pytest.approx(float(reference), rel=1e-11)


VMAPPED_CHECKPOINTED = """
import equinox, diffrax  # before launchjax: equinox's errors raise (EQX_ON_ERROR unset)
import sys
sys.path.insert(0, "tests")
import jax, numpy as np
from test_replay_adjoint import CASES, CHECKPOINTED, LANES, _projectile
f = jax.jacrev(lambda p: _projectile(p, CHECKPOINTED, **CASES["tsit5"]))
np.save(sys.argv[1], np.asarray(jax.jit(jax.vmap(f))(LANES)))
"""

LANES = jnp.stack([P0, P0.at[4].set(13.0), P0.at[4].set(9.0), P0.at[1].set(80.0).at[4].set(13.0)])
"""Launches whose flights end differently: t1 before the impact (two of them), the impact
within the flight, a higher launch."""


def test_checkpointed_reverse_mode_of_a_vmapped_batch_is_each_flights_under_raising_checks(
    tmp_path,
):
    """diffrax's own reverse mode (`simulate`'s default) through a vmapped batch whose lanes
    end differently (at t1, before and after the apogee, and at the impact), in a process
    that imported equinox before launchjax, so that equinox's runtime errors raise: each
    lane's Jacobian is its own flight's (flown here, one at a time, the "tsit5" case's
    program). Before the event conditions kept their derivative w.r.t. time
    (`_solve.diffrax_event`), diffrax's implicit derivative of its event root find solved
    0 / 0: in that process it raised ("A linear solver returned non-finite"), and with errors
    as NaN the three lanes that did not end at an event came back all NaN."""
    env = {k: v for k, v in os.environ.items() if k != "EQX_ON_ERROR"}
    root = pathlib.Path(__file__).resolve().parents[1]
    out = tmp_path / "batched.npy"
    proc = subprocess.run(
        [sys.executable, "-c", VMAPPED_CHECKPOINTED, str(out)],
        env=env,
        cwd=root,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    batched = np.load(out)
    assert batched.shape[0] == len(LANES) and not np.any(np.isnan(batched))
    single = _jacobian(CHECKPOINTED, "tsit5")
    for lane, p in zip(batched, LANES):
        own = np.asarray(single(p))
        assert np.max(np.abs(lane - own)) <= 1e-10 * np.max(np.abs(own))


@pytest.mark.slow  # two reverse-mode compiles of the launch vehicle's flight (~60 s)
def test_replayed_gradient_through_jump_times_and_phases():
    """The launch vehicle's flight: a pad-hold phase, the tower-clear event, the guidance's
    jump times (steps end one ulp before each and the next starts one ulp after: a stage on
    the wrong side of the kick's start gave the kick time's derivative 16 % off in a first
    version), an engine out at 5 s, where the thrust jumps, and an output time exactly there
    (diffrax saves it in the step after the jump: its derivative w.r.t. the output time is the
    later side's; the replay's was the earlier side's, 3.84 against 2.32 m/s^2, in a version
    that gave an output to the step before when it fell between the two). W.r.t. the kick
    time, the kick angle, the attitude loop's bandwidth and that output time."""
    sc = load_scenario(builtin_scenarios()["falcon9_ft"])
    options = sc.options() | dict(t1=20.0, tolerance=sc.tolerance.scaled(100.0))
    del options["ts"]
    guidance = sc.vehicle.command.guidance
    p0 = jnp.array(
        [guidance.kick_time, guidance.kick_angle, sc.vehicle.command.omega_n.values[1], 5.0]
    )

    def outputs(p, adjoint):
        vehicle = eqx.tree_at(
            lambda v: (
                v.command.guidance.kick_time,
                v.command.guidance.kick_angle,
                v.command.omega_n.values,
            ),
            sc.vehicle,
            (p[0], p[1], sc.vehicle.command.omega_n.values.at[1].set(p[2])),
        )
        vehicle = eqx.tree_at(lambda v: v.stages[0].engine_out_time, vehicle, 5.0)
        ts = jnp.concatenate([jnp.arange(0.0, 5.0), p[3:], jnp.arange(6.0, 21.0)])
        traj = simulate(vehicle, sc.env, sc.y0, ts=ts, adjoint=adjoint, **options)
        return jnp.concatenate([traj.ys.v_i.ravel(), traj.ys.q_ib.ravel(), traj.y_final.r_i])

    replayed, checkpointed = (
        np.asarray(jax.jit(jax.jacrev(lambda p, a=a: outputs(p, a)))(p0))
        for a in (ReplayAdjoint(), CHECKPOINTED)
    )
    _assert_same(replayed, checkpointed, rtol=1e-9)


def test_final_state_moves_with_t1_at_the_flow():
    """d r(t1) / d t1 = v(t1) and d t_final / d t1 = 1 for a flight that ends at t1, in
    diffrax's reverse mode (the replay's agrees with it: the t1 column above). A segment after
    the flight's end, which starts at t1, used to hand its start's derivative back to the
    final state, cancelling it: 0 in both modes."""
    adjoint = CHECKPOINTED

    def end(t1):
        traj = simulate(
            RigidBody(MASS, [0.1, 0.2, 0.2], ConstantDrag(0.4, 0.01)),
            ENV,
            initial_state(
                ENV,
                latitude=0.0,
                longitude=0.0,
                altitude=0.0,
                mass=MASS,
                velocity_ned=[40.0, 0.0, -60.0],
            ),
            t1=t1,
            ts=jnp.array([0.0, t1]),
            events=(GroundImpact(),),
            adjoint=adjoint,
        )
        out = jnp.concatenate([traj.y_final.r_i, traj.y_final.v_i, traj.t_final[None]])
        return out, out

    d, out = map(np.asarray, jax.jit(jax.jacrev(end, has_aux=True))(9.5))
    # diffrax differentiates the last step, cut to end at t1: f to that step's error
    # (measured 4e-12 relative; the replay gives f itself).
    np.testing.assert_allclose(d[:3], out[3:6], rtol=1e-10)
    assert d[6] == 1.0
