"""Gradients through `simulate` and vmapped batches of flights.

The case is a point-like projectile (5 kg, constant drag C_D S = 0.4 x 0.01 m^2) over a flat
Earth (uniform g, isothermal exponential atmosphere), launched from the ground with a
North-East-Down velocity. References:

- reverse-mode gradients (`jax.jacrev`, i.e. `jax.grad` of each output) of the impact time and
  downrange w.r.t. the initial velocity (passed through `initial_state` inside the
  differentiated function) and the drag coefficient (`eqx.tree_at`) against central finite
  differences over a small sweep of steps;
- with C_D = 0 (drag-free) the closed forms t_impact = 2 v_up / g, range = 2 v_up v_n / g and
  their derivatives (d t_impact / d v_up = 2 / g: a gradient through an event time);
- `jax.vmap(simulate)` over 64 dispersed flights against a Python loop of the same jitted
  single flight; failed samples (a NaN in the initial velocity, and a sample that runs out of
  `max_steps`) flagged in `traj.status` without disturbing the others; a masked batch loss
  `jnp.where(traj.ok, loss, 0)` and its gradient finite.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax  # noqa: F401  (turns on float64)
from launchjax.aero import ConstantDrag
from launchjax.atmosphere import ExponentialAtmosphere
from launchjax.environment import Environment
from launchjax.events import Apogee, GroundImpact
from launchjax.initial import initial_state
from launchjax.simulate import Tolerance, simulate
from launchjax.trajectory import FlightStatus
from launchjax.vehicle import RigidBody

G = 9.80665
ENV = Environment.flat(G, atmosphere=ExponentialAtmosphere())
MASS = 5.0
VEHICLE = RigidBody(MASS, [0.1, 0.2, 0.2], ConstantDrag(0.4, 0.01))


def _y0(v_ned, body_rates=(0.0, 0.0, 0.0)):
    return initial_state(
        ENV,
        latitude=0.0,
        longitude=0.0,
        altitude=0.0,
        mass=MASS,
        velocity_ned=v_ned,
        body_rates=body_rates,
    )


def _with_cd(cd):
    return eqx.tree_at(lambda v: v.aero.cd, VEHICLE, cd)


# --- Gradients ------------------------------------------------------------------------------

TIGHT = Tolerance().scaled(1e-3)


def _fly(v_north, v_up, cd, events, adjoint=None):
    """(initial state, trajectory) of a launch at (v_north, v_up) [m/s] with drag C_D = cd."""
    y0 = _y0(jnp.stack([v_north, 0.0, -v_up]))
    traj = simulate(
        _with_cd(cd),
        ENV,
        y0,
        t1=100.0,
        ts=jnp.array([0.0, 100.0]),
        events=events,
        tolerance=TIGHT,
        adjoint=adjoint,
    )
    return y0, traj


def _impact(p):
    """(impact time [s], downrange at impact [m]) for p = (v_north, v_up [m/s], C_D)."""
    _, traj = _fly(p[0], p[1], p[2], (GroundImpact(),))
    hit = traj.events["ground_impact"]
    return jnp.stack([hit.t, hit.state.r_i[2]])  # flat Earth: north = +z_e


@pytest.fixture(scope="module")
def impact():
    return jax.jit(_impact), jax.jit(jax.jacrev(_impact))


def _central_differences(f, p, rel_step):
    p = np.asarray(p, dtype=float)
    cols = []
    for k in range(p.size):
        h = rel_step * abs(p[k])
        e = np.zeros_like(p)
        e[k] = h
        cols.append((np.asarray(f(p + e)) - np.asarray(f(p - e))) / (2.0 * h))
    return np.stack(cols, axis=-1)


def test_gradient_matches_central_differences_with_drag(impact):
    f, jac = impact
    p0 = np.array([100.0, 150.0, 0.4])
    j_ad = np.asarray(jac(p0))
    assert np.all(np.isfinite(j_ad)) and np.all(j_ad != 0.0)
    # Truncation error ~h^2 dominates at 1e-3, the solver's noise ~tol/h at 1e-5; the
    # measured relative errors at 1e-4 are <= 1e-7.
    rel = {
        step: np.abs(_central_differences(f, p0, step) - j_ad) / np.abs(j_ad)
        for step in (1e-3, 1e-4, 1e-5)
    }
    assert np.max(rel[1e-4]) < 1e-6, rel
    assert np.max(np.minimum.reduce(list(rel.values()))) < 1e-6, rel


def test_event_time_gradient_matches_closed_form_without_drag(impact):
    f, jac = impact
    v_n, v_up = 60.0, 50.0
    p0 = np.array([v_n, v_up, 0.0])
    t_hit, downrange = np.asarray(f(p0))
    # The height x_e - R is resolved to ~1e-9 m (ulp of 6.4e6 m): measured 2e-11 s, 1e-9 m.
    assert t_hit == pytest.approx(2.0 * v_up / G, abs=1e-9)
    assert downrange == pytest.approx(2.0 * v_up * v_n / G, abs=1e-7)
    j = np.asarray(jac(p0))
    # d t_impact / d (v_n, v_up) and d range / d (v_n, v_up):
    assert abs(j[0, 0]) < 1e-10
    assert j[0, 1] == pytest.approx(2.0 / G, rel=1e-9)
    assert j[1, 0] == pytest.approx(2.0 * v_up / G, rel=1e-9)
    assert j[1, 1] == pytest.approx(2.0 * v_n / G, rel=1e-9)
    # Drag shortens both the flight and the range.
    assert j[0, 2] < 0.0 and j[1, 2] < 0.0


def _apogee_and_impact(p, adjoint=None):
    """(apogee time [s], apogee height [m], impact time [s]) for p = (v_north, v_up [m/s]),
    drag-free: two events in one solve."""
    y0, traj = _fly(p[0], p[1], 0.0, (Apogee(), GroundImpact()), adjoint)
    top, hit = traj.events["apogee"], traj.events["ground_impact"]
    return jnp.stack([top.t, top.state.r_i[0] - y0.r_i[0], hit.t])  # flat Earth: up = +x_e


def test_event_times_differentiate_in_both_modes_without_a_library_solve():
    """Reverse mode differentiates the event times in `simulate` (`_at_event`), not through
    diffrax's root find (a least-squares solve on one value per event: a LAPACK QR, which
    keeps XLA from compiling the loops around it as one function); forward mode through
    diffrax's. Both against the closed forms t_top = v_up / g, h = v_up^2 / (2 g),
    t_impact = 2 v_up / g."""
    import diffrax

    v_n, v_up = 60.0, 50.0
    p0 = jnp.array([v_n, v_up])
    reverse = jax.jit(jax.jacrev(_apogee_and_impact))
    assert "lapack" not in reverse.lower(p0).compile().as_text().lower()
    forward = jax.jit(jax.jacfwd(lambda p: _apogee_and_impact(p, diffrax.ForwardMode())))
    d_dv_up = [1.0 / G, v_up / G, 2.0 / G]  # (t_top, h, t_impact) w.r.t. v_up; 0 w.r.t. v_n
    for jac in (reverse, forward):
        j = np.asarray(jac(p0))
        np.testing.assert_allclose(j[:, 1], d_dv_up, rtol=1e-8)
        assert np.max(np.abs(j[:, 0])) < 1e-8
    values = np.asarray(jax.jit(_apogee_and_impact)(p0))
    np.testing.assert_allclose(values, [v_up / G, v_up**2 / (2 * G), 2 * v_up / G], rtol=1e-9)


# --- Batches --------------------------------------------------------------------------------

N_BATCH = 64
BATCH_TS = jnp.linspace(0.0, 60.0, 31)
MAX_STEPS = 1024  # a nominal flight takes ~250 steps
SPIN_TOO_FAST = 100.0  # [rad/s] roll rate needing more than MAX_STEPS steps to resolve


def _flight(v, roll_rate, cd):
    """One dispersed flight: v = (v_north, v_east, v_up) [m/s], body roll rate [rad/s]."""
    y0 = _y0(jnp.stack([v[0], v[1], -v[2]]), jnp.stack([roll_rate, 0.1, 0.0]))
    return simulate(_with_cd(cd), ENV, y0, t1=60.0, ts=BATCH_TS, max_steps=MAX_STEPS)


def _coast(v, roll_rate, cd):
    """The same flight to a fixed time before any impact, without events."""
    y0 = _y0(jnp.stack([v[0], v[1], -v[2]]), jnp.stack([roll_rate, 0.1, 0.0]))
    return simulate(_with_cd(cd), ENV, y0, t1=15.0, ts=jnp.linspace(0.0, 15.0, 16), events=())


@pytest.fixture(scope="module")
def dispersions():
    rng = np.random.default_rng(20240611)
    v = np.column_stack(
        [
            rng.normal(100.0, 10.0, N_BATCH),
            rng.normal(0.0, 5.0, N_BATCH),
            rng.normal(150.0, 10.0, N_BATCH),
        ]
    )
    return v, rng.normal(0.0, 0.5, N_BATCH)


@pytest.fixture(scope="module")
def flights():
    return jax.jit(_flight), jax.jit(jax.vmap(_flight, in_axes=(0, 0, None)))


def _rel_vector_error(a, b):
    """max over rows of |a - b| / |a| for stacked vectors (trailing axis)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.ndim == 0 or a.shape[-1:] == ():
        a, b = a[..., None], b[..., None]
    return float(np.max(np.linalg.norm(a - b, axis=-1) / np.linalg.norm(a, axis=-1)))


STATE_LEAVES = ("r_i", "v_i", "q_ib", "w_b", "m")


def test_vmap_equals_python_loop_fixed_horizon(dispersions):
    v, roll = dispersions
    single = jax.jit(_coast)
    batch = jax.jit(jax.vmap(_coast, in_axes=(0, 0, None)))(v, roll, 0.4)
    worst = {name: 0.0 for name in STATE_LEAVES}
    for i in range(N_BATCH):
        one = single(v[i], roll[i], 0.4)
        assert int(one.status) == int(batch.status[i]) == FlightStatus.ok
        for name in STATE_LEAVES:
            err = _rel_vector_error(getattr(one.ys, name), getattr(batch.ys, name)[i])
            worst[name] = max(worst[name], err)
    assert max(worst.values()) < 1e-12, worst  # measured 4e-13 (v_i)


def test_vmap_equals_python_loop_with_ground_impact(dispersions, flights):
    v, roll = dispersions
    single, batch_fn = flights
    batch = batch_fn(v, roll, 0.4)
    worst_state, worst_t = 0.0, 0.0
    for i in range(N_BATCH):
        one = single(v[i], roll[i], 0.4)
        assert int(one.status) == int(batch.status[i]) == FlightStatus.event
        assert int(one.num_steps) == int(batch.num_steps[i])
        valid = np.asarray(one.valid)
        np.testing.assert_array_equal(valid, np.asarray(batch.valid[i]))
        for name in STATE_LEAVES:
            a = np.asarray(getattr(one.ys, name))[valid]
            b = np.asarray(getattr(batch.ys, name)[i])[valid]
            worst_state = max(worst_state, _rel_vector_error(a, b))
        t_one = float(one.events["ground_impact"].t)
        worst_t = max(worst_t, abs(t_one - float(batch.events["ground_impact"].t[i])))
    # States up to impact agree to 1e-12 (measured 7e-13). The event time is a root of
    # the height x_e - R, resolved to ~1e-9 m (the ulp of R = 6.4e6 m), i.e. ~1e-11 s at
    # ~150 m/s: batched and unbatched arithmetic differ by a few such ulps (measured 1.7e-10 s).
    assert worst_state < 1e-12, worst_state
    assert worst_t < 1e-9, worst_t


def test_failed_samples_are_flagged_and_others_unaffected(dispersions, flights):
    v, roll = dispersions
    _, batch_fn = flights
    clean = batch_fn(v, roll, 0.4)
    v_bad, roll_bad = v.copy(), roll.copy()
    v_bad[3, 0] = np.nan  # arrives as a traced value: initial_state/simulate cannot check it
    roll_bad[5] = SPIN_TOO_FAST
    bad = batch_fn(v_bad, roll_bad, 0.4)
    status = np.asarray(bad.status)
    assert status[3] == FlightStatus.nonfinite
    assert status[5] == FlightStatus.max_steps
    assert not bool(bad.ok[3]) and not bool(bad.ok[5])
    others = np.setdiff1d(np.arange(N_BATCH), [3, 5])
    assert np.all(status[others] == FlightStatus.event)
    for a, b in zip(
        jax.tree.leaves((clean.ys, clean.events, clean.t_final, clean.valid)),
        jax.tree.leaves((bad.ys, bad.events, bad.t_final, bad.valid)),
    ):
        np.testing.assert_array_equal(np.asarray(a)[others], np.asarray(b)[others])


def _masked_loss(cd, v, roll):
    """Mean downrange at impact over the flights that ended well (others contribute 0)."""
    traj = jax.vmap(_flight, in_axes=(0, 0, None))(v, roll, cd)
    downrange = traj.events["ground_impact"].state.r_i[:, 2]
    return jnp.sum(jnp.where(traj.ok, downrange, 0.0)) / v.shape[0]


def _masked_loss_from(traj):
    downrange = np.asarray(traj.events["ground_impact"].state.r_i[:, 2])
    return float(np.sum(np.where(np.asarray(traj.ok), downrange, 0.0)) / downrange.shape[0])


@pytest.fixture(scope="module")
def masked_value_and_grad():
    return jax.jit(jax.value_and_grad(_masked_loss))


@pytest.mark.slow  # compiles reverse mode through a vmapped, event-terminated solve (~60 s)
def test_masked_batch_loss_and_gradient_finite_with_max_steps_sample(
    dispersions, flights, masked_value_and_grad
):
    _, batch_fn = flights
    v, roll = (x.copy() for x in dispersions)
    roll[5] = SPIN_TOO_FAST
    value, grad = masked_value_and_grad(0.4, v, roll)
    assert np.isfinite(value) and np.isfinite(grad) and grad < 0.0
    # The same flights in two programs compiled apart: they agree to round-off (measured
    # 1.9e-13; the adaptive steps carry a last-bit difference in one flight through its solve).
    assert float(value) == pytest.approx(_masked_loss_from(batch_fn(v, roll, 0.4)), rel=1e-11)
    h = 4e-5
    fd = (
        _masked_loss_from(batch_fn(v, roll, 0.4 + h))
        - _masked_loss_from(batch_fn(v, roll, 0.4 - h))
    ) / (2.0 * h)
    assert float(grad) == pytest.approx(fd, rel=1e-5)


@pytest.mark.slow
def test_masked_batch_loss_and_gradient_finite_with_nan_sample(dispersions, masked_value_and_grad):
    v, roll = (x.copy() for x in dispersions)
    v[3, 0] = np.nan
    value, grad = masked_value_and_grad(0.4, v, roll)
    assert np.isfinite(value) and np.isfinite(grad)
