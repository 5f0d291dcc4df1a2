"""`simulate` against closed-form solutions, and its input validation.

Every reference here is analytic, never an earlier output of the code:

- Kepler orbit (inverse-square gravity, vacuum, no aerodynamics): energy and angular
  momentum conserved, positions from Kepler's equation, the apse passages located by events
  at the times Kepler's equation gives, period 2 pi sqrt(a^3 / mu), return to the start
  after one period.
- Torque-free rigid body (Euler's equations with M = 0): the axisymmetric top's closed-form
  body rates w_b(t) (transverse rate precessing at lambda = (I_t - I_x) / I_t p) and, for an
  asymmetric body with a full inertia tensor, rotational kinetic energy and the inertial
  angular momentum vector H_i = C_ib J w_b conserved.
- Drag-free ballistic flight over a flat Earth with uniform gravity: apogee at v_up / g and
  v_up^2 / (2 g), impact at 2 v_up / g and 2 v_up v_n / g downrange, by the `Apogee` and
  `GroundImpact` events; samples after impact invalid.
- Convergence order of the fixed-step solvers (Euler 1, Heun 2, Bosh3 3, Tsit5 5, Dopri8 8)
  from the error against Kepler's equation as dt halves.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import launchjax  # noqa: F401  (turns on float64)
from launchjax import quaternion as quat
from launchjax.aero import RateDamping
from launchjax.atmosphere import ExponentialAtmosphere, Vacuum
from launchjax.dynamics import FlightState
from launchjax.environment import Environment
from launchjax.events import AltitudeCrossing, Apogee, ConditionEvent, GroundImpact
from launchjax.initial import initial_state
from launchjax.simulate import Tolerance, simulate
from launchjax.trajectory import FlightStatus
from launchjax.vehicle import RigidBody

# --- Kepler orbit ---------------------------------------------------------------------------

KEPLER_ENV = Environment.spherical(omega=0.0, atmosphere=Vacuum())  # PointMassGravity, WGS 84 mu
MU = float(KEPLER_ENV.gravity.mu)
R_PERIGEE = 6678e3  # [m]
ECC = 0.1
SMA = R_PERIGEE / (1.0 - ECC)  # semi-major axis a [m]
P_SEMI = SMA * (1.0 - ECC**2)  # semi-latus rectum p [m]
PERIOD = 2.0 * np.pi * np.sqrt(SMA**3 / MU)  # [s]
MEAN_MOTION = 2.0 * np.pi / PERIOD  # [rad/s]
POINT = RigidBody(1.0, [1.0, 1.0, 1.0])  # no aerodynamics by default


def _orbit_state(nu):
    """Position [m] and velocity [m/s] at true anomaly nu, orbit in the x-y plane, perigee +x."""
    r = P_SEMI / (1.0 + ECC * np.cos(nu))
    v_r = np.sqrt(MU / P_SEMI) * ECC * np.sin(nu)
    v_t = np.sqrt(MU / P_SEMI) * (1.0 + ECC * np.cos(nu))
    c, s = np.cos(nu), np.sin(nu)
    return np.array([r * c, r * s, 0.0]), np.array([v_r * c - v_t * s, v_r * s + v_t * c, 0.0])


def _mean_anomaly(nu):
    ecc_anomaly = 2.0 * np.arctan(np.sqrt((1.0 - ECC) / (1.0 + ECC)) * np.tan(nu / 2.0))
    return ecc_anomaly - ECC * np.sin(ecc_anomaly)


def _kepler_position(mean_anomaly):
    """Position [m] at the given mean anomalies (Kepler's equation by Newton, to round-off)."""
    m = np.asarray(mean_anomaly, dtype=float)
    e_anom = m.copy()
    for _ in range(30):
        e_anom = e_anom - (e_anom - ECC * np.sin(e_anom) - m) / (1.0 - ECC * np.cos(e_anom))
    return np.stack(
        [
            SMA * (np.cos(e_anom) - ECC),
            SMA * np.sqrt(1.0 - ECC**2) * np.sin(e_anom),
            np.zeros_like(e_anom),
        ],
        axis=-1,
    )


def _state(r_i, v_i, w_b=(0.0, 0.0, 0.0), q_ib=(1.0, 0.0, 0.0, 0.0), m=1.0):
    return FlightState(
        r_i=jnp.asarray(r_i, dtype=float),
        v_i=jnp.asarray(v_i, dtype=float),
        q_ib=jnp.asarray(q_ib, dtype=float),
        w_b=jnp.asarray(w_b, dtype=float),
        m=jnp.asarray(m, dtype=float),
    )


NU0 = 0.5  # true anomaly at t = 0 [rad]: after perigee, so no event is armed at the start
T_APOAPSIS = (np.pi - _mean_anomaly(NU0)) / MEAN_MOTION
T_PERIGEE = (2.0 * np.pi - _mean_anomaly(NU0)) / MEAN_MOTION
KEPLER_TS = np.linspace(0.0, PERIOD, 101)

# Radial velocity r.v/|r| [m/s] falls through 0 at apoapsis; y_i rises through 0 at perigee.
APOAPSIS = ConditionEvent(
    lambda t, y, d: jnp.dot(y.r_i, y.v_i) / jnp.linalg.norm(y.r_i), name="apoapsis", direction=False
)
PERIGEE = ConditionEvent(lambda t, y, d: y.r_i[1], name="perigee", direction=True)


@pytest.fixture(scope="module")
def orbit():
    r0, v0 = _orbit_state(NU0)
    run = jax.jit(
        lambda y0: simulate(
            POINT,
            KEPLER_ENV,
            y0,
            t1=PERIOD,
            ts=KEPLER_TS,
            events=(APOAPSIS, PERIGEE),
            tolerance=Tolerance().scaled(1e-3),
        )
    )
    return run(_state(r0, v0)), r0, v0


def test_kepler_energy_and_angular_momentum_conserved(orbit):
    traj, _, _ = orbit
    assert int(traj.status) == FlightStatus.ok
    r, v = np.asarray(traj.ys.r_i), np.asarray(traj.ys.v_i)
    energy = 0.5 * np.sum(v**2, axis=1) - MU / np.linalg.norm(r, axis=1)
    h = np.cross(r, v)
    assert np.allclose(energy[0], -MU / (2.0 * SMA), rtol=1e-13)
    energy_drift = np.max(np.abs(energy / energy[0] - 1.0))
    h_drift = np.max(np.linalg.norm(h - h[0], axis=1)) / np.linalg.norm(h[0])
    assert energy_drift < 1e-9, energy_drift  # measured 7e-14
    assert h_drift < 1e-9, h_drift  # measured 4e-14


def test_kepler_positions_match_keplers_equation(orbit):
    traj, _, _ = orbit
    ref = _kepler_position(_mean_anomaly(NU0) + MEAN_MOTION * KEPLER_TS)
    err = np.max(np.linalg.norm(np.asarray(traj.ys.r_i) - ref, axis=1))
    assert err < 1e-4, err  # [m] over one period (measured 2.3e-6 m)


def test_kepler_returns_to_start_after_one_period(orbit):
    traj, r0, v0 = orbit
    assert float(traj.t_final) == pytest.approx(PERIOD, abs=1e-9)
    assert np.linalg.norm(np.asarray(traj.y_final.r_i) - r0) < 1e-5  # [m], measured 2.3e-6
    assert np.linalg.norm(np.asarray(traj.y_final.v_i) - v0) < 1e-8  # [m/s], measured 2.5e-9


def test_kepler_apse_events_and_period(orbit):
    traj, _, _ = orbit
    apo, peri = traj.events["apoapsis"], traj.events["perigee"]
    assert bool(apo.occurred) and bool(peri.occurred)
    assert abs(float(apo.t) - T_APOAPSIS) < 1e-8  # [s], measured 2.6e-10
    assert abs(float(peri.t) - T_PERIGEE) < 1e-8
    measured_period = 2.0 * (float(peri.t) - float(apo.t))
    assert measured_period == pytest.approx(2.0 * np.pi * np.sqrt(SMA**3 / MU), rel=1e-11)
    r_apoapsis = SMA * (1.0 + ECC)
    assert np.allclose(apo.state.r_i, [-r_apoapsis, 0.0, 0.0], atol=1e-5)
    assert np.allclose(peri.state.r_i, [R_PERIGEE, 0.0, 0.0], atol=1e-5)
    v_perigee = np.sqrt(MU * (1.0 + ECC) / R_PERIGEE)
    assert np.allclose(peri.state.v_i, [0.0, v_perigee, 0.0], atol=1e-8)


# --- Torque-free rigid body -----------------------------------------------------------------

# No gravity, no air: translation is uniform and no torque acts (the model has no
# gravity-gradient torque), so Euler's equations J w' = -w x (J w) hold exactly.
FREE_ENV = Environment.flat(g=0.0)
SPIN_TS = np.linspace(0.0, 20.0, 81)


def _spin(inertia, w0):
    veh = RigidBody(10.0, inertia)
    y0 = initial_state(
        FREE_ENV,
        latitude=0.0,
        longitude=0.0,
        altitude=1000.0,
        mass=10.0,
        euler_ned=(0.3, -0.2, 1.1),
        body_rates=w0,
    )
    return simulate(
        veh, FREE_ENV, y0, t1=SPIN_TS[-1], ts=SPIN_TS, events=(), tolerance=Tolerance().scaled(1e-3)
    )


def _angular_momentum_i(traj, inertia):
    c_ib = np.asarray(jax.vmap(quat.dcm_from_quat)(traj.ys.q_ib))
    return np.einsum("nij,jk,nk->ni", c_ib, inertia, np.asarray(traj.ys.w_b))


def test_axisymmetric_top_precesses_at_closed_form_rate():
    ix, it = 1.2, 3.0
    p, q0, r0 = 2.0, 0.4, -0.7
    traj = _spin([ix, it, it], (p, q0, r0))
    assert int(traj.status) == FlightStatus.ok
    lam = (it - ix) / it * p  # body-frame precession rate of (q, r) [rad/s]
    t = SPIN_TS
    w_ref = np.stack(
        [
            np.full_like(t, p),
            q0 * np.cos(lam * t) + r0 * np.sin(lam * t),
            r0 * np.cos(lam * t) - q0 * np.sin(lam * t),
        ],
        axis=1,
    )
    err = np.max(np.abs(np.asarray(traj.ys.w_b) - w_ref))
    assert err < 1e-9, err  # [rad/s] over 20 s (~4 precession periods); measured 1.2e-12
    h_i = _angular_momentum_i(traj, np.diag([ix, it, it]))
    assert np.max(np.linalg.norm(h_i - h_i[0], axis=1)) / np.linalg.norm(h_i[0]) < 1e-9
    q_norm = np.linalg.norm(np.asarray(traj.ys.q_ib), axis=1)
    assert np.max(np.abs(q_norm - 1.0)) < 1e-12


def test_asymmetric_top_conserves_energy_and_inertial_angular_momentum():
    # A full (non-diagonal) tensor: principal moments 2, 3, 4.5 kg m^2 in rotated axes.
    c = np.asarray(quat.dcm_from_quat(quat.quat_from_euler321(0.4, -0.3, 0.7)))
    inertia = c @ np.diag([2.0, 3.0, 4.5]) @ c.T
    inertia = 0.5 * (inertia + inertia.T)
    w0 = np.array([0.3, 1.2, -0.4])  # tumbling near the intermediate axis
    traj = _spin(inertia, w0)
    assert int(traj.status) == FlightStatus.ok
    w = np.asarray(traj.ys.w_b)
    energy = 0.5 * np.einsum("ni,ij,nj->n", w, inertia, w)
    h_i = _angular_momentum_i(traj, inertia)
    assert np.max(np.abs(energy / energy[0] - 1.0)) < 1e-9
    assert np.max(np.linalg.norm(h_i - h_i[0], axis=1)) / np.linalg.norm(h_i[0]) < 1e-9
    # The body rates really do move (this is not a trivially steady spin).
    assert np.ptp(w[:, 0]) > 0.1


# --- Drag-free ballistic flight over a flat Earth ------------------------------------------

G = 9.80665
V_NORTH, V_UP = 60.0, 50.0  # [m/s]
BALLISTIC_TS = np.linspace(0.0, 12.0, 121)  # impact at 2 v_up / g = 10.197 s


def _ballistic_case():
    """(vehicle, environment, initial state) of the drag-free ballistic flight."""
    env = Environment.flat(G)
    veh = RigidBody(2.0, [0.1, 0.1, 0.1])
    y0 = initial_state(
        env,
        latitude=0.0,
        longitude=0.0,
        altitude=0.0,
        mass=2.0,
        velocity_ned=(V_NORTH, 0.0, -V_UP),
    )
    return veh, env, y0


@pytest.fixture(scope="module")
def ballistic():
    veh, env, y0 = _ballistic_case()
    run = jax.jit(
        lambda y0: simulate(
            veh, env, y0, t1=BALLISTIC_TS[-1], ts=BALLISTIC_TS, events=(Apogee(), GroundImpact())
        )
    )
    return run(y0), env


def test_ballistic_apogee_event(ballistic):
    traj, env = ballistic
    apo = traj.events["apogee"]
    assert bool(apo.occurred)
    assert abs(float(apo.t) - V_UP / G) < 1e-9  # [s], measured 2e-15
    height = float(apo.state.r_i[0] - env.shape.radius)
    assert height == pytest.approx(V_UP**2 / (2.0 * G), abs=1e-7)
    assert np.allclose(apo.state.v_i, [0.0, 0.0, V_NORTH], atol=1e-9)


def test_ballistic_impact_event_and_range(ballistic):
    traj, env = ballistic
    hit = traj.events["ground_impact"]
    t_impact = 2.0 * V_UP / G
    assert bool(hit.occurred)
    assert int(traj.status) == FlightStatus.event
    # measured 6e-11 s: the flat-Earth height x_e - R resolves ~1e-9 m (ulp of 6.4e6 m)
    assert abs(float(hit.t) - t_impact) < 1e-9  # [s]
    assert float(traj.t_final) == float(hit.t)
    downrange = float(hit.state.r_i[2])  # flat Earth: north = +z_e
    assert downrange == pytest.approx(2.0 * V_UP * V_NORTH / G, abs=1e-7)
    assert float(hit.state.r_i[0] - env.shape.radius) == pytest.approx(0.0, abs=1e-7)
    assert np.allclose(hit.state.v_i, [-V_UP, 0.0, V_NORTH], atol=1e-9)


def test_ballistic_samples_follow_parabola_and_are_invalid_after_impact(ballistic):
    traj, env = ballistic
    t = BALLISTIC_TS
    t_impact = 2.0 * V_UP / G
    valid = np.asarray(traj.valid)
    np.testing.assert_array_equal(valid, t <= t_impact)
    ch = traj.channels()
    h_ref = V_UP * t - 0.5 * G * t**2
    assert np.max(np.abs(np.asarray(ch["altitude_m"])[valid] - h_ref[valid])) < 1e-7
    assert np.max(np.abs(np.asarray(ch["v_d_m_s"])[valid] - (G * t - V_UP)[valid])) < 1e-9
    # After impact every sample holds the final (impact) state.
    after = np.asarray(traj.ys.r_i)[~valid]
    assert after.shape[0] > 0
    assert np.allclose(after, np.asarray(traj.y_final.r_i)[None], rtol=0, atol=0)


# --- Convergence order of the fixed-step solvers ---------------------------------------------

ORDER_T1 = PERIOD / 2.0  # perigee to apoapsis
ORDER_CASES = {
    # solver: (nominal order, numbers of steps over ORDER_T1; asymptotic, above round-off)
    "euler": (1, (2000, 4000, 8000)),
    "heun": (2, (200, 400, 800)),
    "bosh3": (3, (100, 200, 400)),
    "tsit5": (5, (128, 256, 512)),
    "dopri8": (8, (8, 16, 32)),
}


@pytest.mark.parametrize("solver", list(ORDER_CASES))
def test_fixed_step_convergence_order(solver):
    order, steps = ORDER_CASES[solver]
    r0, v0 = _orbit_state(0.0)
    y0 = _state(r0, v0)
    ref = _kepler_position(MEAN_MOTION * ORDER_T1)
    run = jax.jit(
        lambda dt: (
            simulate(
                POINT,
                KEPLER_ENV,
                y0,
                t1=ORDER_T1,
                ts=jnp.array([0.0, ORDER_T1]),
                events=(),
                solver=solver,
                dt=dt,
            ).y_final.r_i
        )
    )
    errors = np.array([np.linalg.norm(np.asarray(run(ORDER_T1 / n)) - ref) for n in steps])
    assert np.all(errors > 1e-7), errors  # stay well above round-off (~1e-9 m)
    observed = np.log2(errors[:-1] / errors[1:])
    assert np.all(np.abs(observed - order) < 0.5), (solver, errors, observed)


# --- Input validation -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def pad():
    env = Environment.flat(G)
    y0 = initial_state(env, latitude=0.0, longitude=0.0, altitude=10.0, mass=1.0)
    return RigidBody(1.0, [1.0, 1.0, 1.0]), env, y0


@pytest.mark.parametrize("t0, t1", [(0.0, 0.0), (5.0, 1.0)])
def test_rejects_t1_not_after_t0(pad, t0, t1):
    veh, env, y0 = pad
    with pytest.raises(ValueError, match="t1"):
        simulate(veh, env, y0, t0=t0, t1=t1)


def test_rejects_unknown_solver(pad):
    veh, env, y0 = pad
    with pytest.raises(ValueError, match="solver"):
        simulate(veh, env, y0, t1=1.0, solver="rk45")


def test_rejects_an_unknown_step_control_and_one_with_a_fixed_step(pad):
    veh, env, y0 = pad
    with pytest.raises(ValueError, match=r"step_control must be one of \['integral', 'pi'\]"):
        simulate(veh, env, y0, t1=1.0, step_control="PI")
    with pytest.raises(ValueError, match="step_control='pi' needs adaptive stepping"):
        simulate(veh, env, y0, t1=1.0, step_control="pi", dt=0.1)


def _roll_decay(clp, t0=0.0):
    """A body flying at 100 m/s in air of constant density 1 kg/m^3, rolling at p0 = 2 rad/s
    under linear rate damping only: p' = -lambda p, lambda = -qbar S b^2 C_lp / (2 V I_xx).
    Returns (lambda, p0, env, vehicle, y0 at t0)."""
    rho, speed, area, span, i_xx, p0 = 1.0, 100.0, 1.0, 2.0, 10.0, 2.0
    lam = -(0.5 * rho * speed**2) * area * span**2 * clp / (2 * speed * i_xx)
    env = Environment.flat(g=0.0, atmosphere=ExponentialAtmosphere(rho, 1e12))
    vehicle = RigidBody(100.0, [i_xx, 20.0, 20.0], RateDamping(area, span, 1.0, clp, 0.0, 0.0))
    y0 = initial_state(
        env,
        latitude=0.0,
        longitude=0.0,
        altitude=1000.0,
        mass=100.0,
        velocity_ned=[speed, 0.0, 0.0],
        body_rates=(p0, 0.0, 0.0),
        t0=t0,
    )
    return lam, p0, env, vehicle, y0


def test_pi_step_control_settles_at_the_stability_limit_of_a_stiff_roll_decay():
    """A body rolling under linear rate damping only (`_roll_decay`), lambda = 50 /s, so
    p = p0 exp(-lambda t) and the roll angle is p0 / lambda (1 - exp(-lambda t)). After the
    first 0.1 s the solution is ~0 and Tsit5's steps are bounded by its stability alone
    (h lambda >= -3.5: at least 286 steps in 20 s). Integral step control cycles there (a
    step past the limit is rejected, the next is short); PI control settles near it, in fewer
    steps. Both agree with the closed form to the tolerances."""
    t1 = 20.0
    lam, p0, env, vehicle, y0 = _roll_decay(clp=-5.0)
    assert lam == pytest.approx(50.0)
    ts = jnp.array([0.0, 0.02, 0.05, 0.1, t1])
    tolerance = Tolerance().scaled(1e4)  # rates 1e-5 rad/s, quaternion 1e-5
    steps = {}
    for control in ("integral", "pi"):
        traj = simulate(
            vehicle, env, y0, t1=t1, ts=ts, events=(), tolerance=tolerance, step_control=control
        )
        assert traj.status_name() == "ok"
        steps[control] = int(traj.num_steps)
        for k, t in enumerate(np.asarray(ts)):
            phi = p0 / lam * (1.0 - np.exp(-lam * t))
            # y0's attitude followed by the roll phi about body x (SciPy's composition is the
            # Hamilton product; its quaternions are scalar-last).
            rolled = Rotation.from_quat(np.roll(np.asarray(y0.q_ib), -1)) * Rotation.from_rotvec(
                [phi, 0.0, 0.0]
            )
            q_exact = np.roll(rolled.as_quat(), 1)
            np.testing.assert_allclose(traj.ys.w_b[k], [p0 * np.exp(-lam * t), 0, 0], atol=2e-5)
            np.testing.assert_allclose(traj.ys.q_ib[k], q_exact, atol=1e-6)
    assert steps["integral"] > 20.0 * lam / 3.6  # bounded by stability, not accuracy
    assert steps["pi"] < 0.9 * steps["integral"], steps


def test_a_flight_that_starts_just_before_a_jump_time_resumes_its_step_size():
    """Linear roll damping at lambda = 2 /s (p = p0 exp(-lambda t), accuracy-bound steps),
    started one ULP before a declared jump time, as `simulate`'s segment after an event
    found just before a jump starts (the rocket's burnout, one ULP before its thrust curve's
    last knot). The first step is cut to one ULP; the next resumes the step the controller
    asked for (`launchjax._solve.Resuming`), so the flight takes the steps it takes without
    the jump, not ~14 more growing 10 x each from 1e-16 s (diffrax's `PIDController` alone:
    the following step is sized from the cut one). Both on the closed form."""
    t_jump, t1 = 1.0, 4.0
    t0 = float(np.nextafter(t_jump, 0.0))
    lam, p0, env, vehicle, y0 = _roll_decay(clp=-0.2, t0=t0)
    assert lam == pytest.approx(2.0)
    ts = jnp.linspace(t0, t1, 5)
    options = dict(t0=t0, t1=t1, ts=ts, events=(), tolerance=Tolerance().scaled(100.0))
    steps = {}
    for name, jumps in (("no jump", None), ("jump one ULP in", [t_jump])):
        traj = simulate(vehicle, env, y0, jump_ts=jumps, **options)
        assert traj.status_name() == "ok"
        steps[name] = int(traj.num_steps)
        p_exact = p0 * np.exp(-lam * (np.asarray(ts) - t0))
        np.testing.assert_allclose(traj.ys.w_b[:, 0], p_exact, atol=1e-6)
    assert steps["no jump"] > 10, steps  # sized by the error, not by the interval
    assert steps["jump one ULP in"] <= steps["no jump"] + 2, steps


@pytest.mark.parametrize("ts", [[-0.5, 0.5], [0.0, 1.5], [0.5, 0.2], [0.0, np.nan, 1.0]])
def test_rejects_ts_outside_interval(pad, ts):
    veh, env, y0 = pad
    with pytest.raises(ValueError, match="ts"):
        simulate(veh, env, y0, t1=1.0, ts=jnp.asarray(ts))


@pytest.mark.parametrize("leaf", ["r_i", "v_i", "q_ib", "w_b", "m"])
def test_rejects_nan_in_concrete_y0(pad, leaf):
    veh, env, y0 = pad
    bad = y0.__class__(
        **{
            name: (getattr(y0, name) * jnp.nan if name == leaf else getattr(y0, name))
            for name in ("r_i", "v_i", "q_ib", "w_b", "m", "extra")
        }
    )
    with pytest.raises(ValueError, match=f"y0.{leaf}"):
        simulate(veh, env, bad, t1=1.0)


@pytest.mark.parametrize("dt0", [0.0, -0.1, np.nan])
def test_rejects_a_first_step_that_is_not_positive(pad, dt0):
    # (Before: accepted, and the flight ended at t0 as max_steps, its t0 row "valid" inf.)
    veh, env, y0 = pad
    with pytest.raises(ValueError, match="dt0"):
        simulate(veh, env, y0, t1=1.0, dt0=dt0)


def test_rejects_nan_in_a_concrete_extra_state(pad):
    veh, env, y0 = pad
    bad = y0.__class__(y0.r_i, y0.v_i, y0.q_ib, y0.w_b, y0.m, {"lag": jnp.array([0.0, jnp.nan])})
    with pytest.raises(ValueError, match=r"y0.extra\['lag'\] must be finite"):
        simulate(veh, env, bad, t1=1.0)


def test_a_flight_that_takes_no_step_has_no_valid_output():
    # One step allowed, and it is rejected (dt0 far too large for the tolerance): the flight
    # stops at t0 having saved nothing, so no row is valid (before: the t0 row, holding inf).
    from test_montecarlo import _model  # a ballistic body with drag on a round Earth

    veh, env, y0, _ = _model().build()
    ts = jnp.array([0.0, 30.0, 60.0])
    traj = jax.jit(
        lambda y: simulate(veh, env, y, t1=60.0, ts=ts, dt0=10.0, max_steps=1, events=())
    )(y0)
    assert traj.status_name() == "max_steps" and float(traj.t_final) == 0.0
    assert not np.any(np.asarray(traj.valid))
    assert np.all(np.isfinite(np.asarray(traj.ys.r_i)))


def test_initial_state_rejects_nan_velocity():
    with pytest.raises(ValueError, match="velocity_ned"):
        initial_state(
            Environment.flat(G),
            latitude=0.0,
            longitude=0.0,
            altitude=0.0,
            mass=1.0,
            velocity_ned=(jnp.nan, 0.0, 0.0),
        )


def test_rejects_duplicate_event_names(pad):
    veh, env, y0 = pad
    with pytest.raises(ValueError, match="event names"):
        simulate(veh, env, y0, t1=1.0, events=(GroundImpact(), GroundImpact(altitude=5.0)))


# --- The event root finder ------------------------------------------------------------------


@pytest.mark.parametrize(
    "g, lo, hi, root, tol, steps",
    [
        (lambda t: t**3 - 2.0, 1.0, 2.0, 2.0 ** (1.0 / 3.0), 1e-9, 20),
        (lambda t: 3.0 - jnp.exp(t), 0.0, 2.0, np.log(3.0), 1e-9, 20),  # falling through zero
        (lambda t: jnp.tanh(50.0 * (t - 0.3)), 0.0, 1.0, 0.3, 1e-9, 30),  # steep, flat away
        # A triple root converges only linearly, and is flat: 1e7 (1e-6)^3 = 1e-11 [N].
        (lambda t: 1e7 * (t - 0.25) ** 3, 0.0, 1.0, 0.25, 1e-6, 200),
        (lambda t: t - 1.0, 1.0, 3.0, 1.0, 1e-12, 5),  # zero at the lower end
        (lambda t: t + 1.0, 0.0, 1.0, 1.0, 0.0, 2),  # no sign change: the upper end
    ],
)
def test_event_root_finder_locates_roots_in_the_step(g, lo, hi, root, tol, steps):
    import optimistix as optx

    from launchjax._solve import EventRootFinder as _EventRootFinder

    # As diffrax calls it: one value per event, exactly 0 for the events not triggered.
    def fn(t, _):
        return [jnp.zeros(()), g(t), jnp.zeros(())]

    options = dict(lower=jnp.asarray(lo), upper=jnp.asarray(hi))
    finder = _EventRootFinder(rtol=1e-12, atol=1e-8)
    sol = optx.root_find(fn, finder, jnp.asarray(hi), options=options, throw=False)
    assert sol.result == optx.RESULTS.successful
    assert abs(float(sol.value) - root) <= tol
    assert int(sol.stats["num_steps"]) <= steps


def test_event_root_finder_time_derivative_is_the_implicit_one():
    import optimistix as optx

    from launchjax._solve import EventRootFinder as _EventRootFinder

    def root(p):  # t^2 = p on [0.5, 3]: t = sqrt(p), dt/dp = 1 / (2 sqrt(p))
        def fn(t, p):
            return [t**2 - p]

        options = dict(lower=jnp.asarray(0.5), upper=jnp.asarray(3.0))
        finder = _EventRootFinder(rtol=1e-12, atol=1e-8)
        return optx.root_find(fn, finder, jnp.asarray(3.0), p, options=options).value

    assert float(root(2.0)) == pytest.approx(np.sqrt(2.0), abs=1e-10)
    assert float(jax.grad(root)(2.0)) == pytest.approx(0.5 / np.sqrt(2.0), rel=1e-9)


def test_flat_state_layout_round_trips_with_leading_axes():
    """The solver integrates the state as one vector: flattening and unflattening (also of a
    stack of saved states, leading axes kept) returns every leaf, an extra PyTree included."""
    from launchjax.simulate import _Flat

    y = FlightState(
        r_i=jnp.arange(3.0),
        v_i=jnp.arange(3.0, 6.0),
        q_ib=jnp.arange(6.0, 10.0),
        w_b=jnp.arange(10.0, 13.0),
        m=jnp.asarray(13.0),
        extra={"a": jnp.arange(14.0, 20.0).reshape(2, 3), "b": jnp.zeros(0)},
    )
    flat = _Flat.of(y)
    vector = flat.flatten(y)
    np.testing.assert_array_equal(vector, np.arange(20.0))
    back = flat.unflatten(vector)
    assert jax.tree.structure(back) == jax.tree.structure(y)
    for a, b in zip(jax.tree.leaves(back), jax.tree.leaves(y)):
        np.testing.assert_array_equal(a, b)
    stacked = flat.unflatten(jnp.stack([vector, vector + 1.0]))
    assert stacked.extra["a"].shape == (2, 2, 3)
    np.testing.assert_array_equal(stacked.m, [13.0, 14.0])


def test_flat_state_rejects_integer_leaves():
    from launchjax.simulate import _Flat

    with pytest.raises(ValueError, match=r"y0\['count'\]: state leaves must be floating point"):
        _Flat.of({"count": jnp.zeros(2, dtype=int)})


def test_event_conditions_are_traced_once_per_flight():
    """diffrax calls each event condition at a solve's start, at every step's end and in the root
    find; all of these share one trace (`launchjax._solve.event_conditions`), which keeps the
    tracing of a flight with events short. A user event that counts its traces, with a
    crossing whose time is known: the climb rate falls through V_UP / 2 at V_UP / (2 g) (the
    flat Earth's up is the inertial x axis)."""
    veh, env, y0 = _ballistic_case()
    traces = []

    def climb_rate_above_half(t, y, diag):
        traces.append(t)
        return y.v_i[0] - 0.5 * V_UP

    half = ConditionEvent(climb_rate_above_half, name="half_climb_rate", direction=False)
    events = (half, Apogee(), GroundImpact())
    traj = jax.jit(
        lambda y0: simulate(veh, env, y0, t1=BALLISTIC_TS[-1], ts=BALLISTIC_TS, events=events)
    )(y0)
    assert len(traces) == 1
    record = traj.events["half_climb_rate"]
    assert bool(record.occurred)
    assert abs(float(record.t) - V_UP / (2.0 * G)) < 1e-9


def test_a_flight_called_outside_jit_is_compiled_once_per_structure():
    """`simulate` called with concrete values compiles the flight once per structure: the
    same event traces once for two initial states (arrays: traced), again for another t1 (a
    Python number: part of the structure); the models come back as given, and the flight is
    the one `jax.jit` flies. (Before, every call traced the whole flight again.)"""
    veh, env, y0 = _ballistic_case()
    traces = []

    def climb_rate_above_half(t, y, diag):
        traces.append(t)
        return y.v_i[0] - 0.5 * V_UP

    events = (ConditionEvent(climb_rate_above_half, name="half", direction=False), Apogee())
    t1 = float(BALLISTIC_TS[-1])
    slower = eqx.tree_at(lambda y: y.v_i, y0, 0.9 * y0.v_i)
    first = simulate(veh, env, y0, t1=t1, events=events)
    second = simulate(veh, env, slower, t1=t1, events=events)
    assert len(traces) == 1
    assert first.vehicle is veh and first.env is env
    simulate(veh, env, y0, t1=t1 - 1.0, events=events)
    assert len(traces) == 2
    jitted = jax.jit(lambda y: simulate(veh, env, y, t1=t1, events=events))(y0)
    assert len(traces) == 3  # inside a transformation: traced into the caller's program
    np.testing.assert_allclose(first.ys.r_i, jitted.ys.r_i, rtol=1e-13)
    half = V_UP / (2.0 * G)
    assert abs(float(first.events["half"].t) - half) < 1e-9
    assert float(second.events["half"].t) != float(first.events["half"].t)


# --- Two events in one solver step ----------------------------------------------------------


@pytest.mark.parametrize("order", [1, -1])
def test_the_earlier_of_two_events_in_one_step_is_found_first(order):
    # A drag-free drop from 100 m takes a few large steps: 80 and 60 m are passed in one of
    # them, 20 m (a terminal impact) and 10 m in another. diffrax finds the condition listed
    # first; before, the other one, though earlier, never fired (the terminal impact at 20 m
    # was flown through to t1, 390 m underground, status ok).
    env = Environment.flat(G)
    y0 = initial_state(env, latitude=0.0, longitude=0.0, altitude=100.0, mass=1.0)
    body = RigidBody(1.0, [1.0, 1.0, 1.0])

    def fall(h):
        return np.sqrt(2 * (100.0 - h) / G)

    crossings = (
        AltitudeCrossing(80.0, "a80", direction=False),
        AltitudeCrossing(60.0, "a60", direction=False),
    )
    ends = (AltitudeCrossing(10.0, "a10", direction=False), GroundImpact(altitude=20.0))
    events = crossings[::order] + ends[::order]
    traj = jax.jit(
        lambda y: simulate(body, env, y, t1=10.0, ts=jnp.linspace(0, 10, 11), events=events)
    )(y0)
    assert traj.status_name() == "event"
    assert float(traj.t_final) == pytest.approx(fall(20.0), abs=1e-9)
    for name, h in (("a80", 80.0), ("a60", 60.0), ("ground_impact", 20.0)):
        rec = traj.events[name]
        assert bool(rec.occurred) and float(rec.t) == pytest.approx(fall(h), abs=1e-9), name
    assert not bool(traj.events["a10"].occurred)
    np.testing.assert_array_equal(np.asarray(traj.valid), np.arange(11) <= 4)


@pytest.mark.parametrize("h0, offset", [(10.0, None), (10.0, 1e-10), (10.0, 0.0)])
def test_a_ground_impact_beside_another_event_in_its_step_is_not_lost(h0, offset):
    """A shot up at 100 m/s from h0, with another event listed before the terminal impact
    whose crossing falls in the impact's solver step: a timer 0.05 s after the impact, or a
    descent through `offset` m, tied with the impact within its root find (before, for 0 m:
    flown on underground to t1 with status ok)."""
    env = Environment.flat(G)
    body = RigidBody(10.0, [1.0, 1.0, 1.0])
    y0 = initial_state(
        env, latitude=0.0, longitude=0.0, altitude=h0, mass=10.0, velocity_ned=(0, 0, -100.0)
    )
    t_hit = (100.0 + np.sqrt(100.0**2 + 2 * G * h0)) / G
    if offset is None:
        first = ConditionEvent(lambda t, y, d: t_hit + 0.05 - t, name="other", direction=False)
    else:
        first = AltitudeCrossing(offset, "other", direction=False)
    traj = simulate(body, env, y0, t1=40.0, events=(first, GroundImpact()))
    assert traj.status_name() == "event"
    assert bool(traj.events["ground_impact"].occurred)
    assert float(traj.t_final) == pytest.approx(t_hit, abs=1e-8)


def test_reverse_mode_differentiates_an_event_time_by_the_event_s_own_parameter():
    """d t_impact / d (the ground's altitude h_g) = -1 / sqrt(v0^2 - 2 g h_g), in both modes
    (before: reverse mode failed, the event's parameters closed over by its condition)."""
    import diffrax

    env = Environment.flat(G)
    body = RigidBody(10.0, [1.0, 1.0, 1.0])
    y0 = initial_state(
        env, latitude=0.0, longitude=0.0, altitude=0.0, mass=10.0, velocity_ned=(0, 0, -100.0)
    )

    def t_impact(h_ground, adjoint=None):
        events = (Apogee(), GroundImpact(altitude=h_ground))
        traj = simulate(body, env, y0, t1=40.0, events=events, adjoint=adjoint)
        return traj.events["ground_impact"].t

    h_g = -50.0
    exact = -1.0 / np.sqrt(100.0**2 - 2 * G * h_g)
    assert float(jax.jit(jax.grad(t_impact))(h_g)) == pytest.approx(exact, rel=1e-9)
    forward = jax.jit(jax.jacfwd(lambda h: t_impact(h, diffrax.ForwardMode())))
    assert float(forward(h_g)) == pytest.approx(exact, rel=1e-9)


def test_a_condition_at_exactly_zero_at_the_start_does_not_cost_the_impact():
    """A body dropped from rest: its apogee condition (the vertical speed) starts at exactly
    0 and falls, which diffrax never fires. The impact ends the flight (a first version of
    the missed-crossing check flew that segment again with the impact muted, to t1)."""
    env = Environment.flat(G)
    body = RigidBody(10.0, [1.0, 1.0, 1.0])
    y0 = initial_state(env, latitude=0.0, longitude=0.0, altitude=100.0, mass=10.0)
    traj = simulate(body, env, y0, t1=40.0, events=(Apogee(), GroundImpact()))
    assert traj.status_name() == "event" and bool(traj.events["ground_impact"].occurred)
    assert float(traj.t_final) == pytest.approx(np.sqrt(2 * 100.0 / G), abs=1e-8)
    # A rising and a falling timer tied at 5 s, then the impact: all three fire.
    timers = (
        ConditionEvent(lambda t, y, d: 5.0 - t, name="fall", direction=False),
        ConditionEvent(lambda t, y, d: t - 5.0, name="rise", direction=True),
    )
    y0 = initial_state(
        env, latitude=0.0, longitude=0.0, altitude=10.0, mass=10.0, velocity_ned=(0, 0, -100.0)
    )
    traj = simulate(body, env, y0, t1=40.0, events=(*timers, GroundImpact()))
    assert traj.status_name() == "event"
    for name in ("fall", "rise", "ground_impact"):
        assert bool(traj.events[name].occurred), name
    assert float(traj.events["fall"].t) == pytest.approx(5.0, abs=1e-8)
