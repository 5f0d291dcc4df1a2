"""Tests of launchjax.tvc: gimbal geometry (delta, kappa) <-> (pitch, yaw), the actuator, the
open-loop commands, and the sign of the thrust moment.

References are closed forms:
- u_thrust_b = [cos d, sin d cos k, sin d sin k] (DESIGN.md section 2), and the pitch/yaw
  pair defined by the thrust line's slopes, u ~ [1, tan(yaw), tan(pitch)];
- the actuator law x' = knee((lim(c) - x) / tau, r), lim(c) = knee(|c|, c_max) c/|c|, with
  knee(x, L) = x up to 0.8 L and 0.8 L + 0.2 L tanh((|x| - 0.8 L) / (0.2 L)) beyond, whose
  step response has an exact solution: a first-order lag e0 exp(-t/tau) below the knee, and
  above it a closed-form approach to the rate limit (`test_actuator_step_response_...`);
- the thrust moment about the CG, M = (r_g - r_cg) x T u: for a gimbal a distance l aft of
  the CG, M = (0, l T u_z, -l T u_y), so positive pitch (u_z > 0) gives a positive (nose-up)
  pitching moment, and the variable-mass Euler equation starting from rest, w' = J^-1 M.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import launchjax as lj
from launchjax.dynamics import evaluate
from launchjax.launch_vehicle import LaunchVehicle, Stage
from launchjax.propulsion import Engine
from launchjax.tvc import (
    ConstantGimbal,
    GimbalActuator,
    GimbalSchedule,
    ZeroGimbal,
    delta_kappa_from_pitch_yaw,
    pitch_yaw_from_delta_kappa,
    thrust_direction,
    thrust_direction_from_pitch_yaw,
)

DEG = np.pi / 180.0


def _wrap(angle):
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


# --- Geometry -------------------------------------------------------------------------------


def test_thrust_direction_closed_form_and_unit_norm():
    d, k = np.meshgrid(np.linspace(0.0, 89.0, 37) * DEG, np.linspace(-180.0, 180.0, 49) * DEG)
    u = np.asarray(thrust_direction(d, k))
    assert u.shape == d.shape + (3,)
    expected = np.stack([np.cos(d), np.sin(d) * np.cos(k), np.sin(d) * np.sin(k)], axis=-1)
    np.testing.assert_allclose(u, expected, rtol=0, atol=1e-16)
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, rtol=0, atol=2e-16)
    # kappa measured from body +y towards body +z.
    np.testing.assert_allclose(
        thrust_direction(0.1, 0.0), [np.cos(0.1), np.sin(0.1), 0], atol=1e-16
    )
    np.testing.assert_allclose(
        thrust_direction(0.1, np.pi / 2), [np.cos(0.1), 0, np.sin(0.1)], atol=1e-16
    )


def test_thrust_direction_from_pitch_yaw_slopes():
    p, y = np.meshgrid(np.linspace(-80.0, 80.0, 33) * DEG, np.linspace(-80.0, 80.0, 29) * DEG)
    u = np.asarray(thrust_direction_from_pitch_yaw(p, y))
    np.testing.assert_allclose(np.linalg.norm(u, axis=-1), 1.0, rtol=0, atol=3e-16)
    assert np.all(u[..., 0] > 0)
    np.testing.assert_allclose(u[..., 2] / u[..., 0], np.tan(p), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(u[..., 1] / u[..., 0], np.tan(y), rtol=1e-14, atol=1e-15)


def test_pitch_yaw_to_delta_kappa_round_trip():
    p, y = np.meshgrid(np.linspace(-80.0, 80.0, 41) * DEG, np.linspace(-80.0, 80.0, 41) * DEG)
    d, k = delta_kappa_from_pitch_yaw(p, y)
    assert np.all(np.asarray(d) >= 0) and np.all(np.asarray(d) < np.pi / 2)
    # Same thrust line both ways.
    np.testing.assert_allclose(
        thrust_direction(d, k), thrust_direction_from_pitch_yaw(p, y), rtol=0, atol=4e-16
    )
    p2, y2 = pitch_yaw_from_delta_kappa(d, k)
    np.testing.assert_allclose(p2, p, rtol=0, atol=2e-15)
    np.testing.assert_allclose(y2, y, rtol=0, atol=2e-15)


def test_delta_kappa_to_pitch_yaw_round_trip():
    d, k = np.meshgrid(np.linspace(0.5, 85.0, 35) * DEG, np.linspace(-179.0, 180.0, 60) * DEG)
    p, y = pitch_yaw_from_delta_kappa(d, k)
    # The closed form: tan(pitch) = tan d sin k, tan(yaw) = tan d cos k.
    np.testing.assert_allclose(np.tan(p), np.tan(d) * np.sin(k), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.tan(y), np.tan(d) * np.cos(k), rtol=1e-12, atol=1e-15)
    d2, k2 = delta_kappa_from_pitch_yaw(p, y)
    np.testing.assert_allclose(d2, d, rtol=0, atol=2e-15)
    np.testing.assert_allclose(_wrap(np.asarray(k2) - k), 0.0, rtol=0, atol=1e-14)
    # Single axes: pitch is the clock angle +90 deg, yaw 0 deg.
    np.testing.assert_allclose(pitch_yaw_from_delta_kappa(0.1, np.pi / 2), (0.1, 0.0), atol=1e-16)
    np.testing.assert_allclose(pitch_yaw_from_delta_kappa(0.1, 0.0), (0.0, 0.1), atol=1e-16)
    np.testing.assert_allclose(delta_kappa_from_pitch_yaw(-0.1, 0.0), (0.1, -np.pi / 2), atol=1e-15)


def test_zero_deflection_is_regular():
    d, k = delta_kappa_from_pitch_yaw(0.0, 0.0)
    assert float(d) == 0.0 and float(k) == 0.0
    jac = jax.jacobian(lambda v: jnp.stack(delta_kappa_from_pitch_yaw(v[0], v[1])))(jnp.zeros(2))
    assert np.all(np.isfinite(jac))
    jac = jax.jacobian(lambda v: jnp.stack(pitch_yaw_from_delta_kappa(v[0], v[1])))(jnp.zeros(2))
    assert np.all(np.isfinite(jac))
    np.testing.assert_allclose(jac, [[0.0, 0.0], [1.0, 0.0]], atol=1e-16)  # d(pitch, yaw)/dd at k=0
    jac = jax.jacobian(lambda v: thrust_direction_from_pitch_yaw(v[0], v[1]))(jnp.zeros(2))
    np.testing.assert_allclose(jac, [[0.0, 0.0], [0.0, 1.0], [1.0, 0.0]], atol=1e-16)
    # Deflections whose squares underflow (< 1e-154 rad): finite derivatives (before: NaN).
    jac = jax.jacobian(lambda v: jnp.stack(delta_kappa_from_pitch_yaw(v[0], v[1])))(
        jnp.full(2, 1e-160)
    )
    assert np.all(np.isfinite(jac))


# --- Actuator -------------------------------------------------------------------------------


def _knee(x, limit, knee=0.8):
    """The limiters' law (numpy): x up to knee * limit, then k + w tanh((|x| - k) / w)."""
    k, w = knee * limit, (1 - knee) * limit
    a = np.abs(x)
    return np.where(a <= k, x, np.sign(x) * (k + w * np.tanh((a - k) / w)))


def test_actuator_limit_keeps_commands_inside_the_cone():
    act = GimbalActuator(delta_max=5.0 * DEG, time_constant=0.1, rate_max=20.0 * DEG)
    dm = 5.0 * DEG
    rng = np.random.default_rng(3)
    for size in (1e-6, 1e-3, 0.05, 0.0698, 0.0873, 0.2, 1.0, 10.0):
        direction = rng.normal(size=2)
        direction /= np.linalg.norm(direction)
        command = size * direction
        out = np.asarray(act.limit(command))
        if size <= 0.8 * dm:  # inside the knee: the command itself (before: dm tanh(|c|/dm))
            np.testing.assert_array_equal(out, command)
        # Radial, the knee law's magnitude; strictly inside the cone, on it once tanh is 1.
        np.testing.assert_allclose(out, _knee(size, dm) * direction, rtol=1e-14, atol=0)
        assert np.linalg.norm(out) < dm if size < 1.0 else np.linalg.norm(out) <= dm
    # A constant 3 deg command of a 5 deg cone is 3 deg (the tanh law settled at 2.685 deg).
    np.testing.assert_array_equal(act.limit(jnp.array([3.0 * DEG, 0.0])), [3.0 * DEG, 0.0])
    # C2 across the knee: slope 1 and no curvature on both sides.
    g = jax.grad(lambda x: act.limit(jnp.stack([x, 0.0]))[0])
    h = jax.grad(g)
    for x in (0.8 * dm * (1 - 1e-9), 0.8 * dm * (1 + 1e-9)):
        assert float(g(x)) == pytest.approx(1.0, abs=1e-8)
        assert abs(float(h(x))) < 1e-6
    # At zero: zero, with the identity as Jacobian (no NaN).
    np.testing.assert_array_equal(act.limit(jnp.zeros(2)), 0.0)
    np.testing.assert_allclose(jax.jacobian(act.limit)(jnp.zeros(2)), np.eye(2), rtol=0)


def test_actuator_rate_lag_and_rate_limit():
    tau, r = 0.1, 20.0 * DEG
    act = GimbalActuator(delta_max=5.0 * DEG, time_constant=tau, rate_max=r)
    # Up to 0.8 of the rate limit: the first-order lag (target - x) / tau itself.
    command = jnp.array([0.01, -0.02])
    error = np.array([1e-3, -2e-2])
    x = act.limit(command) - error
    np.testing.assert_allclose(act.rate(x, command), error / tau, rtol=1e-13)
    # Large error: each axis at (just below) the rate limit, with the error's sign.
    # (From one edge of the cone towards the other: e / (tau r) = 2 * 0.952 * 5 / 2 = 4.8.)
    command = jnp.array([1.0, -1.0])
    rate = np.asarray(act.rate(-act.limit(command), command))
    assert np.all(np.abs(rate) > 0.99 * r) and np.all(np.abs(rate) < r)
    assert rate[0] > 0 > rate[1]
    fast = GimbalActuator(delta_max=5.0 * DEG, time_constant=1e-3, rate_max=r)
    np.testing.assert_allclose(np.abs(fast.rate(jnp.zeros(2), command)), r, rtol=1e-15)
    # The law itself at an error past the knee: 0.03 rad / tau = 0.86 r.
    e = np.asarray(act.limit(jnp.array([0.03, 0.0])))
    np.testing.assert_allclose(
        act.rate(jnp.zeros(2), jnp.array([0.03, 0.0])), _knee(e / tau, r), rtol=1e-14
    )


@pytest.mark.parametrize(("target", "r"), [(1e-3, 0.35), (0.08, 0.1)])
def test_actuator_step_response_exact_solution(target, r):
    """The error e = lim(c) - x of a step obeys e' = -knee(e / tau, r): e0 exp(-t / tau) below
    the knee k = 0.8 r tau; above it, with e = tau (k + b u), b = 0.2 r, the time to go from u0
    to u is b tau (G(u0) - G(u)), G(u) = (k u - b ln(k cosh u + b sinh u)) / (k^2 - b^2)."""
    tau, dm = 0.05, 0.0873
    act = GimbalActuator(delta_max=dm, time_constant=tau, rate_max=r)
    command = jnp.array([target, 0.0])
    rate = jax.jit(lambda x: act.rate(jnp.array([x, 0.0]), command)[0])
    sol = solve_ivp(
        lambda t, x: [float(rate(x[0]))],
        (0.0, 1.0),
        [0.0],
        rtol=1e-11,
        atol=1e-14,
        dense_output=True,
    )
    e0 = float(_knee(target, dm))  # the limited command (0.08 is past the cone's knee)
    assert float(act.limit(command)[0]) == pytest.approx(e0, rel=1e-14)
    k, b = 0.8 * r, 0.2 * r
    t_knee = 0.0
    if e0 / tau > k:  # the ramp towards the rate limit first
        u0 = (e0 / tau - k) / b
        u = np.linspace(u0, 0.0, 41)

        def big_g(u):
            return (k * u - b * np.log(k * np.cosh(u) + b * np.sinh(u))) / (k**2 - b**2)

        t = b * tau * (big_g(u0) - big_g(u))
        np.testing.assert_allclose(sol.sol(t)[0], e0 - tau * (k + b * u), rtol=0, atol=1e-9)
        t_knee, e_knee = t[-1], tau * k
        assert t_knee > 0.3  # most of the way at ~r: e0 / r = 0.79 s
    else:
        e_knee = e0
    t = t_knee + np.linspace(0.0, 1.0 - t_knee, 41)
    lag = e0 - e_knee * np.exp(-(t - t_knee) / tau)
    np.testing.assert_allclose(sol.sol(t)[0], lag, rtol=0, atol=1e-9)


def test_actuator_rejects_bad_parameters():
    for kwargs, field in (
        ({"delta_max": 0.0}, "delta_max"),
        ({"delta_max": 0.5 * np.pi}, "delta_max"),  # pitch/yaw: below 90 deg only
        ({"time_constant": -0.1}, "time_constant"),
        ({"rate_max": np.nan}, "rate_max"),
    ):
        with pytest.raises(ValueError, match=field):
            GimbalActuator(**kwargs)


# --- Commands -------------------------------------------------------------------------------


def test_gimbal_commands():
    command, roll = ZeroGimbal()(0.0, None, None, None)
    np.testing.assert_array_equal(command, 0.0)
    assert float(roll) == 0.0
    command, roll = ConstantGimbal(0.02, 0.7, roll_moment=150.0)(3.0, None, None, None)
    np.testing.assert_allclose(command, pitch_yaw_from_delta_kappa(0.02, 0.7), rtol=1e-15)
    np.testing.assert_allclose(np.tan(command), np.tan(0.02) * np.array([np.sin(0.7), np.cos(0.7)]))
    assert float(roll) == 150.0
    schedule = GimbalSchedule([0.0, 10.0, 20.0], [0.0, 0.02, 0.0], [0.01, 0.01, -0.01])
    np.testing.assert_allclose(schedule(5.0, None, None, None)[0], [0.01, 0.01], rtol=1e-15)
    np.testing.assert_allclose(schedule(15.0, None, None, None)[0], [0.01, 0.0], atol=1e-17)
    np.testing.assert_allclose(schedule(99.0, None, None, None)[0], [0.0, -0.01], rtol=0)
    np.testing.assert_array_equal(schedule.jump_times(), [0.0, 10.0, 20.0])
    assert ZeroGimbal().jump_times().shape == (0,)
    with pytest.raises(ValueError, match="increasing"):
        GimbalSchedule([0.0, 0.0], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="pitch"):
        GimbalSchedule([0.0, 1.0], [0.0], [0.0, 0.0])
    with pytest.raises(ValueError):
        ConstantGimbal(np.nan, 0.0)


# --- The thrust moment's sign ------------------------------------------------------------------

THRUST, GIMBAL_X, CG_X = 200e3, 1.0, 9.0  # gimbal l = 8 m aft of the CG
INERTIA = np.array([2e3, 4e5, 5e5])


def _vehicle():
    mass = lj.LinearMassProperties(4e3, 1e4, (CG_X, 0, 0), (CG_X, 0, 0), INERTIA, INERTIA)
    stage = Stage(
        dry_mass=3e3,
        propellant_mass=6e3,
        engine=Engine(THRUST, 60.0, 0.0),
        n_engines=1,
        massprops=mass,
        aero=lj.NoAerodynamics(),
        gimbal_point=(GIMBAL_X, 0.0, 0.0),
    )
    return LaunchVehicle([stage], 1e3)


@jax.jit
def _moment_and_rate(gimbal):
    """Loads and w' in flight (phase 1, vacuum, at rest) with the actuator at `gimbal`."""
    vehicle = _vehicle()
    env = lj.Environment(omega=0.0, atmosphere=lj.Vacuum(), gravity=lj.PointMassGravity())
    y = lj.initial_state(
        env,
        latitude=0.0,
        longitude=0.0,
        altitude=1e3,
        mass=vehicle.mass0(),
        euler_ned=(0.0, np.pi / 2, 0.0),
        extra=gimbal,
    )
    dy, diag = evaluate(jnp.asarray(0.0), y, vehicle, env, 1)
    return diag.loads, dy.w_b


@pytest.mark.parametrize(("pitch", "yaw"), [(0.02, 0.0), (-0.03, 0.0), (0.0, 0.02), (0.03, -0.04)])
def test_gimbal_moment_direction(pitch, yaw):
    loads, w_dot = _moment_and_rate(jnp.array([pitch, yaw]))
    u = np.asarray(thrust_direction_from_pitch_yaw(pitch, yaw))
    np.testing.assert_allclose(loads.thrust_b, THRUST * u, rtol=1e-15)
    np.testing.assert_allclose(loads.gimbal, [pitch, yaw], rtol=0)
    lever = CG_X - GIMBAL_X
    expected = np.array([0.0, lever * THRUST * u[2], -lever * THRUST * u[1]])
    np.testing.assert_allclose(loads.moment_b, expected, rtol=1e-14, atol=1e-9)
    # Positive pitch: tail pushed towards +z, positive (nose-up) pitching moment and rate.
    assert np.sign(loads.moment_b[1]) == np.sign(pitch)
    assert np.sign(loads.moment_b[2]) == -np.sign(yaw)
    # From rest, w' = J^-1 M (J_dot w vanishes with w = 0).
    np.testing.assert_allclose(w_dot, expected / INERTIA, rtol=1e-13, atol=1e-12)
    # The actuator state moves towards the (zero) command at the actuator law's rate.
    np.testing.assert_allclose(
        loads.extra_dot, GimbalActuator().rate(jnp.array([pitch, yaw]), jnp.zeros(2)), rtol=1e-15
    )
