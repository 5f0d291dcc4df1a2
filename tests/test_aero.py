"""Tests of launchjax.aero: air data, constant drag, rate damping, coefficient tables.

References: closed forms computed by hand (numpy) from the conventions in the module
docstring, scipy.interpolate.RegularGridInterpolator for the table interpolation, and the
static-stability sign rule (a centre of pressure behind the CG turns the nose into the wind).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

import launchjax  # noqa: F401  (turns on float64)
from launchjax import aero as A

RNG = np.random.default_rng(7)
RHO, SOUND = 1.1, 320.0  # density [kg/m^3], speed of sound [m/s]

air_data = jax.jit(A.air_data)


@eqx.filter_jit
def loads(model, air, cg_b):
    return model.loads(air, cg_b)


def _air(v_air_b, w_air_b=(0.0, 0.0, 0.0), w_b=None, rho=RHO):
    w_air_b = jnp.asarray(w_air_b, dtype=float)
    w_b = w_air_b if w_b is None else jnp.asarray(w_b, dtype=float)
    return air_data(jnp.asarray(v_air_b, dtype=float), rho, SOUND, w_air_b, w_b)


def _v_from_angles(speed, alpha, beta):
    """Body-axis air velocity with angle of attack alpha and sideslip beta."""
    return speed * np.array(
        [np.cos(alpha) * np.cos(beta), np.sin(beta), np.sin(alpha) * np.cos(beta)]
    )


# --- air data --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "v",
    [
        (100.0, 0.0, 0.0),
        (100.0, 0.0, 10.0),
        (100.0, -20.0, 0.0),
        (50.0, 30.0, -40.0),
        (-80.0, 5.0, 20.0),  # flying backwards: alpha beyond 90 deg
        (0.0, 0.0, 3.0),
    ],
)
def test_air_data_angles_for_known_velocities(v):
    u, vv, w = v
    speed = np.sqrt(u * u + vv * vv + w * w)
    air = _air(v)
    np.testing.assert_allclose(air.airspeed, speed, rtol=1e-15)
    np.testing.assert_allclose(air.mach, speed / SOUND, rtol=1e-15)
    np.testing.assert_allclose(air.qbar, 0.5 * RHO * speed**2, rtol=1e-15)
    np.testing.assert_allclose(air.alpha, np.arctan2(w, u), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(air.beta, np.arcsin(vv / speed), rtol=1e-14, atol=1e-15)
    # Total angle of attack: the angle between body x and the air velocity.
    np.testing.assert_allclose(air.alpha_total, np.arccos(u / speed), rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(air.density, RHO)


def test_air_data_angles_round_trip_from_alpha_beta():
    alpha, beta = np.deg2rad(7.0), np.deg2rad(-3.0)
    air = _air(_v_from_angles(250.0, alpha, beta))
    np.testing.assert_allclose([air.alpha, air.beta], [alpha, beta], rtol=1e-13)
    # cos(alpha_t) = cos(alpha) cos(beta).
    np.testing.assert_allclose(air.alpha_total, np.arccos(np.cos(alpha) * np.cos(beta)), rtol=1e-12)


def test_air_data_angles_are_zero_for_round_off_airspeed():
    # On the pad the air-relative velocity is round-off of the Earth's rotation, ~1e-14
    # m/s: its direction is no angle of attack (before: alpha_t up to 180 deg in summaries).
    air = _air([-1e-14, 3e-15, -2e-15])
    for name in ("alpha", "beta", "alpha_total"):
        assert float(getattr(air, name)) == 0.0, name
    slow = _air([1e-4, 0.0, 1e-5])  # above the floor: a real, if slow, flow
    np.testing.assert_allclose(slow.alpha, np.arctan2(1e-5, 1e-4), rtol=1e-14)


def test_air_data_zero_and_gradient_safe_at_rest():
    air = _air(np.zeros(3))
    for name in ("airspeed", "mach", "qbar", "alpha", "beta", "alpha_total"):
        assert float(getattr(air, name)) == 0.0, name

    def outputs(v):
        a = A.air_data(v, RHO, SOUND, jnp.zeros(3), jnp.zeros(3))
        return jnp.stack([a.airspeed, a.mach, a.qbar, a.alpha, a.beta, a.alpha_total])

    jac = jax.jit(jax.jacobian(outputs))(jnp.zeros(3))
    assert np.all(np.isfinite(jac))
    # Also along the body axis (v = w = 0, u > 0): alpha_t's cone point.
    jac = jax.jit(jax.jacobian(outputs))(jnp.array([30.0, 0.0, 0.0]))
    assert np.all(np.isfinite(jac))
    np.testing.assert_allclose(jac[3], [0.0, 0.0, 1.0 / 30.0], atol=1e-15)  # d alpha / dw
    np.testing.assert_allclose(jac[4], [0.0, 1.0 / 30.0, 0.0], atol=1e-15)  # d beta / dv


# --- no aero / constant drag -----------------------------------------------------------------


def test_no_aerodynamics_is_zero():
    f, m = loads(A.NoAerodynamics(), _air([100.0, 5.0, 3.0]), jnp.zeros(3))
    np.testing.assert_array_equal(f, np.zeros(3))
    np.testing.assert_array_equal(m, np.zeros(3))


def test_constant_drag_force():
    cd, area = 0.47, 0.0182
    v = np.array([120.0, -15.0, 40.0])
    speed = np.linalg.norm(v)
    f, m = loads(A.ConstantDrag(cd, area), _air(v), jnp.array([1.0, 2.0, 3.0]))
    expected = -0.5 * RHO * speed**2 * area * cd * v / speed
    np.testing.assert_allclose(f, expected, rtol=1e-14)
    np.testing.assert_array_equal(m, np.zeros(3))


def test_constant_drag_at_rest_and_gradients():
    drag = A.ConstantDrag(0.3, 2.0)

    def fx(model, v):
        return model.loads(A.air_data(v, RHO, SOUND, jnp.zeros(3), jnp.zeros(3)), jnp.zeros(3))[0]

    f0 = jax.jit(fx)(drag, jnp.zeros(3))
    np.testing.assert_array_equal(f0, np.zeros(3))
    jac = jax.jit(jax.jacobian(fx, argnums=1))(drag, jnp.zeros(3))
    assert np.all(np.isfinite(jac)) and np.all(jac == 0.0)
    # d F / d cd = -qbar S v_hat.
    v = jnp.array([0.0, 0.0, -50.0])
    g = jax.jit(jax.jacobian(lambda cd: fx(A.ConstantDrag(cd, 2.0), v)))(0.3)
    np.testing.assert_allclose(g, [0.0, 0.0, 0.5 * RHO * 2500.0 * 2.0], rtol=1e-14)


# --- rate damping ----------------------------------------------------------------------------

S, B, C = 0.5, 1.2, 0.8
CLP, CMQ, CNR = -0.4, -3.0, -1.5


def _damping_expected(speed, rate, v_floor, rho=RHO):
    qbar = 0.5 * rho * speed**2
    vv = max(speed, v_floor)
    p, q, r = rate
    return np.array(
        [
            qbar * S * B * CLP * p * B / (2 * vv),
            qbar * S * C * CMQ * q * C / (2 * vv),
            qbar * S * B * CNR * r * B / (2 * vv),
        ]
    )


def test_rate_damping_moments():
    model = A.RateDamping(S, B, C, CLP, CMQ, CNR)
    v = np.array([80.0, 3.0, -4.0])
    rate = np.array([0.3, -0.2, 0.1])
    f, m = loads(model, _air(v, w_air_b=rate), jnp.zeros(3))
    np.testing.assert_array_equal(f, np.zeros(3))
    np.testing.assert_allclose(m, _damping_expected(np.linalg.norm(v), rate, 0.1524), rtol=1e-14)
    # Damping: each moment opposes its rate.
    assert np.all(np.asarray(m) * rate < 0)


def test_rate_damping_speed_floor():
    v_min = 2.0
    model = A.RateDamping(S, B, C, CLP, CMQ, CNR, v_min=v_min)
    rate = np.array([1.0, 2.0, -3.0])
    for speed in (0.5, 1.999, 2.0, 5.0):
        _, m = loads(model, _air([speed, 0.0, 0.0], w_air_b=rate), jnp.zeros(3))
        np.testing.assert_allclose(m, _damping_expected(speed, rate, v_min), rtol=1e-14)
    # At rest: zero moment, finite gradient w.r.t. the airspeed.
    _, m = loads(model, _air(np.zeros(3), w_air_b=rate), jnp.zeros(3))
    np.testing.assert_array_equal(m, np.zeros(3))
    jac = jax.jit(
        jax.jacobian(lambda v: model.loads(A.air_data(v, RHO, SOUND, rate, rate), jnp.zeros(3))[1])
    )(jnp.zeros(3))
    assert np.all(np.isfinite(jac))


def test_rate_damping_air_vs_inertial_rate():
    w_air = np.array([0.1, 0.2, 0.3])
    w_b = w_air + np.array([7e-5, -3e-5, 1e-5])  # differs by an Earth-rate-sized term
    air = _air([60.0, 0.0, 0.0], w_air_b=w_air, w_b=w_b)
    speed = 60.0
    _, m_air = loads(A.RateDamping(S, B, C, CLP, CMQ, CNR), air, jnp.zeros(3))
    _, m_in = loads(A.RateDamping(S, B, C, CLP, CMQ, CNR, inertial_rate=True), air, jnp.zeros(3))
    np.testing.assert_allclose(m_air, _damping_expected(speed, w_air, 0.1524), rtol=1e-14)
    np.testing.assert_allclose(m_in, _damping_expected(speed, w_b, 0.1524), rtol=1e-14)
    assert not np.allclose(m_air, m_in, rtol=1e-9, atol=0)


# --- axisymmetric tables ---------------------------------------------------------------------

AX_MACH = np.array([0.5, 1.5, 3.0])
AX_ALPHA = np.array([0.0, 0.1, 0.2])
AX_CA = np.array([[0.30, 0.32, 0.36], [0.50, 0.54, 0.60], [0.40, 0.42, 0.46]])
AX_CN = np.array([[0.0, 0.25, 0.55], [0.0, 0.35, 0.75], [0.0, 0.30, 0.62]])
AX_AREA = 10.5
X_CG = -20.0  # body x of the CG from the nose tip [m]


def _axisym(x_cp):
    return A.AxisymmetricTables(AX_MACH, AX_ALPHA, AX_CA, AX_CN, x_cp, AX_AREA)


def _v_axisym(mach, alpha_t, clock):
    """Air velocity at total angle alpha_t, lateral part at clock angle from +y to +z."""
    speed = mach * SOUND
    return speed * np.array(
        [np.cos(alpha_t), np.sin(alpha_t) * np.cos(clock), np.sin(alpha_t) * np.sin(clock)]
    )


def test_axisymmetric_hand_computed_case():
    x_cp = np.array([-24.0, -26.0, -25.0])
    model = _axisym(x_cp)
    mach, alpha_t, clock = 1.0, 0.05, np.deg2rad(60.0)
    v = _v_axisym(mach, alpha_t, clock)
    cg = np.array([X_CG, 0.01, -0.02])
    f, m = loads(model, _air(v), jnp.asarray(cg))
    # Mach 1.0 is halfway between knots 0.5 and 1.5; alpha_t 0.05 halfway between 0 and 0.1.
    ca = 0.25 * (0.30 + 0.32 + 0.50 + 0.54)
    cn = 0.25 * (0.0 + 0.25 + 0.0 + 0.35)
    xcp = 0.5 * (-24.0 - 26.0)
    qs = 0.5 * RHO * (mach * SOUND) ** 2 * AX_AREA
    lateral = np.array([0.0, np.cos(clock), np.sin(clock)])  # unit lateral air velocity
    expected_f = qs * (-ca * np.array([1.0, 0.0, 0.0]) - cn * lateral)
    np.testing.assert_allclose(f, expected_f, rtol=1e-12)
    expected_m = np.cross(np.array([xcp, 0.0, 0.0]) - cg, expected_f)
    np.testing.assert_allclose(m, expected_m, rtol=1e-12, atol=1e-9)
    # The normal force is opposite the lateral air velocity.
    f_lat = np.asarray(f)[1:]
    np.testing.assert_allclose(f_lat / np.linalg.norm(f_lat), -lateral[1:], rtol=1e-12)


def _restoring(m_b, v_b):
    """> 0 when the moment turns body x towards the air velocity (reduces alpha_t)."""
    return float(np.dot(np.cross(m_b, [1.0, 0.0, 0.0]), v_b / np.linalg.norm(v_b)))


@pytest.mark.parametrize("clock_deg", [0.0, 90.0, 200.0])
def test_axisymmetric_cp_behind_cg_is_statically_stable(clock_deg):
    v = _v_axisym(2.0, 0.08, np.deg2rad(clock_deg))
    cg = jnp.array([X_CG, 0.0, 0.0])
    _, m_stable = loads(_axisym(np.full(3, X_CG - 4.0)), _air(v), cg)  # cp 4 m behind
    _, m_unstable = loads(_axisym(np.full(3, X_CG + 4.0)), _air(v), cg)  # cp 4 m ahead
    assert _restoring(np.asarray(m_stable), v) > 0
    assert _restoring(np.asarray(m_unstable), v) < 0
    np.testing.assert_allclose(m_stable, -np.asarray(m_unstable), rtol=1e-13)
    assert abs(float(m_stable[0])) < 1e-9  # no roll moment from an axisymmetric body


def test_axisymmetric_pitch_and_yaw_moment_signs():
    cg = jnp.array([X_CG, 0.0, 0.0])
    stable = _axisym(np.full(3, X_CG - 3.0))
    # alpha > 0 (w > 0): nose-down pitching moment (C_m_alpha < 0).
    _, m = loads(stable, _air(_v_from_angles(500.0, 0.05, 0.0)), cg)
    assert m[1] < 0 and abs(float(m[2])) < 1e-9
    # beta > 0 (v > 0): positive yawing moment, the nose turns into the wind (C_n_beta > 0).
    _, m = loads(stable, _air(_v_from_angles(500.0, 0.0, 0.05)), cg)
    assert m[2] > 0 and abs(float(m[1])) < 1e-9


def test_axisymmetric_zero_incidence_and_clamping():
    model = _axisym(np.full(3, -25.0))
    # alpha_t = 0: pure axial force.
    f, m = loads(model, _air(_v_axisym(1.5, 0.0, 0.0)), jnp.array([X_CG, 0.0, 0.0]))
    qs = 0.5 * RHO * (1.5 * SOUND) ** 2 * AX_AREA
    np.testing.assert_allclose(f, [-qs * 0.50, 0.0, 0.0], rtol=1e-14)
    np.testing.assert_allclose(m, np.zeros(3), atol=1e-12)
    # Outside the tables the coefficients are clamped (Mach 5 -> 3, alpha_t 0.3 -> 0.2).
    v = _v_axisym(5.0, 0.3, 0.5 * np.pi)
    f, _ = loads(model, _air(v), jnp.array([X_CG, 0.0, 0.0]))
    qs = 0.5 * RHO * (5.0 * SOUND) ** 2 * AX_AREA
    np.testing.assert_allclose(f, [-qs * 0.46, 0.0, -qs * 0.62], rtol=1e-12, atol=1e-9)


def test_axisymmetric_normal_force_gradient_at_zero_incidence():
    """dF/dw at alpha_t = 0 is -qbar S C_N_alpha / V (the force is smooth there)."""
    model = _axisym(np.full(3, -25.0))
    mach = 1.0
    speed = mach * SOUND

    def force(v):
        return model.loads(A.air_data(v, RHO, SOUND, jnp.zeros(3), jnp.zeros(3)), jnp.zeros(3))[0]

    jac = jax.jit(jax.jacobian(force))(jnp.array([speed, 0.0, 0.0]))
    cn_alpha = 0.5 * (0.25 + 0.35) / 0.1  # dC_N/dalpha_t at Mach 1, first segment
    qs = 0.5 * RHO * speed**2 * AX_AREA
    np.testing.assert_allclose(jac[1, 1], -qs * cn_alpha / speed, rtol=1e-12)
    np.testing.assert_allclose(jac[2, 2], -qs * cn_alpha / speed, rtol=1e-12)
    # ...and it agrees with a central difference just off zero incidence.
    h = 1e-4
    e = jnp.array([0.0, 0.0, 1.0])
    v0 = jnp.array([speed, 0.0, 0.0]) + 10.0 * h * e
    fd = (jax.jit(force)(v0 + h * e) - jax.jit(force)(v0 - h * e)) / (2 * h)
    np.testing.assert_allclose(jax.jit(jax.jacobian(force))(v0)[:, 2], fd, rtol=1e-6, atol=1e-6)


# --- wind-axis tables ------------------------------------------------------------------------

W_ALPHA = np.deg2rad([-10.0, 0.0, 5.0, 15.0])
W_BETA = np.deg2rad([-8.0, 0.0, 8.0])
W_MACH = np.array([0.2, 0.9, 1.2, 4.0])
W_SHAPE = (4, 3, 4)
W_AREA, W_SPAN, W_CHORD = 3.0, 2.0, 1.5


def _wind_model(tables, r_ref=(0.0, 0.0, 0.0)):
    return A.WindAxisTables(W_ALPHA, W_BETA, W_MACH, *tables, W_AREA, W_SPAN, W_CHORD, r_ref)


def _const_tables(cl=0.0, cd=0.0, cy=0.0, cll=0.0, cm=0.0, cn=0.0):
    return [np.full(W_SHAPE, c) for c in (cl, cd, cy, cll, cm, cn)]


def _random_tables():
    """Six random coefficient tables, C_D's >= 0 (`WindAxisTables` refuses a negative drag)."""
    tables = [RNG.normal(size=W_SHAPE) for _ in range(6)]
    tables[1] = np.abs(tables[1])
    return tables


def test_wind_axis_drag_along_minus_x_at_zero_angles():
    model = _wind_model(_const_tables(cl=0.4, cd=0.3, cy=0.2))
    speed = 0.5 * SOUND
    f, _ = loads(model, _air([speed, 0.0, 0.0]), jnp.zeros(3))
    qs = 0.5 * RHO * speed**2 * W_AREA
    # At alpha = beta = 0 wind axes = body axes: drag -x, side force +y, lift -z.
    np.testing.assert_allclose(f, qs * np.array([-0.3, 0.2, -0.4]), rtol=1e-14)


def test_wind_axis_drag_opposes_velocity_lift_perpendicular():
    alpha, beta = np.deg2rad(6.0), np.deg2rad(-4.0)
    v = _v_from_angles(0.9 * SOUND, alpha, beta)
    v_hat = v / np.linalg.norm(v)
    qs = 0.5 * RHO * np.dot(v, v) * W_AREA
    f_drag, _ = loads(_wind_model(_const_tables(cd=0.5)), _air(v), jnp.zeros(3))
    np.testing.assert_allclose(f_drag, -qs * 0.5 * v_hat, rtol=1e-13)
    f_lift, _ = loads(_wind_model(_const_tables(cl=0.8)), _air(v), jnp.zeros(3))
    f_lift = np.asarray(f_lift)
    np.testing.assert_allclose(np.linalg.norm(f_lift), qs * 0.8, rtol=1e-13)
    assert abs(np.dot(f_lift, v_hat)) < 1e-9 * qs
    # Lift: -z_wind = [sin a, 0, -cos a], i.e. up (-z body) for a positive alpha.
    np.testing.assert_allclose(f_lift, qs * 0.8 * np.array([np.sin(alpha), 0, -np.cos(alpha)]))
    assert f_lift[2] < 0
    # Side force along +y_wind, perpendicular to both.
    f_side, _ = loads(_wind_model(_const_tables(cy=0.3)), _air(v), jnp.zeros(3))
    f_side = np.asarray(f_side)
    assert abs(np.dot(f_side, v_hat)) < 1e-9 * qs and abs(np.dot(f_side, f_lift)) < 1e-6 * qs**2
    # (x_wind, y_wind, z_wind) right-handed: x_wind x y_wind = z_wind = -lift direction.
    np.testing.assert_allclose(
        np.cross(v_hat, f_side / np.linalg.norm(f_side)),
        -f_lift / np.linalg.norm(f_lift),
        atol=1e-12,
    )


def _wind_axes(alpha, beta):
    """C_bw, columns x_w, y_w, z_w in body axes: C_wb = R3(beta) R2(-alpha) (passive)."""
    ca, sa, cb, sb = np.cos(-alpha), np.sin(-alpha), np.cos(beta), np.sin(beta)
    r2 = np.array([[ca, 0, -sa], [0, 1, 0], [sa, 0, ca]])
    r3 = np.array([[cb, sb, 0], [-sb, cb, 0], [0, 0, 1]])
    c_bw = (r3 @ r2).T
    # x_wind is the air-velocity direction.
    np.testing.assert_allclose(c_bw[:, 0], _v_from_angles(1.0, alpha, beta), atol=1e-15)
    return c_bw


def test_wind_axis_trilinear_against_scipy():
    tables = _random_tables()
    model = _wind_model(tables)  # r_ref at the CG below: moments are the reference moments
    refs = [RegularGridInterpolator((W_ALPHA, W_BETA, W_MACH), t) for t in tables]
    points = np.column_stack(
        [
            RNG.uniform(np.deg2rad(-14.0), np.deg2rad(20.0), 12),
            RNG.uniform(np.deg2rad(-12.0), np.deg2rad(12.0), 12),
            RNG.uniform(0.0, 5.0, 12),
        ]
    )
    lengths = np.array([W_SPAN, W_CHORD, W_SPAN])
    for alpha, beta, mach in points:
        v = _v_from_angles(mach * SOUND, alpha, beta)
        f, m = loads(model, _air(v), jnp.zeros(3))
        qs = 0.5 * RHO * (mach * SOUND) ** 2 * W_AREA
        clamped = [
            np.clip(alpha, W_ALPHA[0], W_ALPHA[-1]),
            np.clip(beta, W_BETA[0], W_BETA[-1]),
            np.clip(mach, W_MACH[0], W_MACH[-1]),
        ]
        c = np.array([r(clamped)[0] for r in refs])
        c_bw = _wind_axes(alpha, beta)
        f_w = c_bw.T @ np.asarray(f) / qs  # wind-axis force coefficients
        np.testing.assert_allclose(f_w, [-c[1], c[2], -c[0]], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(np.asarray(m) / (qs * lengths), c[3:], rtol=1e-10, atol=1e-12)


def test_wind_axis_moment_reference_transfer():
    tables = _const_tables(cl=0.5, cd=0.2, cy=-0.1, cll=0.01, cm=-0.05, cn=0.02)
    r_ref = np.array([-3.0, 0.1, -0.2])
    cg = np.array([-5.0, 0.02, 0.03])
    model = _wind_model(tables, r_ref)
    air = _air(_v_from_angles(0.9 * SOUND, np.deg2rad(4.0), np.deg2rad(2.0)))
    f, m_ref = loads(model, air, jnp.asarray(r_ref))  # CG at the reference point
    f2, m_cg = loads(model, air, jnp.asarray(cg))
    np.testing.assert_allclose(f2, f, rtol=1e-15)
    np.testing.assert_allclose(m_cg, np.asarray(m_ref) + np.cross(r_ref - cg, f), rtol=1e-12)
    qs = 0.5 * RHO * float(air.airspeed) ** 2 * W_AREA
    np.testing.assert_allclose(
        m_ref, qs * np.array([0.01 * W_SPAN, -0.05 * W_CHORD, 0.02 * W_SPAN]), rtol=1e-12
    )


# --- composite -------------------------------------------------------------------------------


def test_composite_sums_parts():
    drag = A.ConstantDrag(0.4, 2.0)
    damp = A.RateDamping(S, B, C, CLP, CMQ, CNR)
    axis = _axisym(np.full(3, -24.0))
    air = _air(_v_axisym(1.2, 0.07, 1.0), w_air_b=[0.1, -0.2, 0.05])
    cg = jnp.array([X_CG, 0.0, 0.0])
    total_f, total_m = loads(A.CompositeAerodynamics(drag, damp, axis), air, cg)
    parts = [loads(p, air, cg) for p in (drag, damp, axis)]
    np.testing.assert_allclose(total_f, sum(np.asarray(p[0]) for p in parts), rtol=1e-14)
    np.testing.assert_allclose(total_m, sum(np.asarray(p[1]) for p in parts), rtol=1e-14)


# --- bad inputs ------------------------------------------------------------------------------


def _axisym_args(**kw):
    args = dict(
        mach=AX_MACH, alpha_total=AX_ALPHA, ca=AX_CA, cn=AX_CN, x_cp=np.zeros(3), area=AX_AREA
    )
    args.update(kw)
    return args


def _wind_args(**kw):
    args = dict(
        alpha=W_ALPHA, beta=W_BETA, mach=W_MACH,
        **dict(zip(("cl", "cd", "cy", "cll", "cm", "cn"), _const_tables())),
        area=W_AREA, span=W_SPAN, chord=W_CHORD, r_ref=np.zeros(3),
    )  # fmt: skip
    args.update(kw)
    return args


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(mach=[0.5, 0.5, 3.0]), "mach"),
        (dict(mach=[3.0, 1.5, 0.5]), "mach"),
        (dict(alpha_total=[0.0, 0.2, 0.1]), "alpha_total"),
        (dict(alpha_total=[0.0]), "alpha_total"),
        # Degrees where radians are meant (before: accepted, a table far beyond 180 deg).
        (dict(alpha_total=[0.0, 10.0, 20.0]), "alpha_total"),
        (dict(mach=[-0.5, 1.5, 3.0]), "mach"),
        (dict(mach=[0.5, np.nan, 3.0]), "mach"),
        (dict(ca=np.zeros((3, 2))), "ca"),
        (dict(cn=np.zeros((2, 3))), "cn"),
        (dict(cn=np.full((3, 3), np.nan)), "cn"),
        (dict(x_cp=np.zeros(2)), "x_cp"),
        (dict(area=-1.0), "area"),
        (dict(area=0.0), "area"),
    ],
)
def test_axisymmetric_bad_inputs(kw, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        A.AxisymmetricTables(**_axisym_args(**kw))


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(alpha=W_ALPHA[::-1]), "alpha"),
        (dict(beta=[0.0, 0.0, 0.1]), "beta"),
        (dict(alpha=[-10.0, 0.0, 5.0, 15.0]), "alpha"),  # degrees: before, accepted
        (dict(beta=[-2.0, 0.0, 2.0]), "beta"),  # beyond +-pi/2
        (dict(mach=[[0.2, 0.9]]), "mach"),
        (dict(cl=np.zeros((4, 3, 3))), "cl"),
        (dict(cm=np.zeros((3, 4, 4))), "cm"),
        (dict(cll=np.zeros((4, 4, 3))), "cll"),
        (dict(area=-3.0), "area"),
        (dict(span=0.0), "span"),
        (dict(chord=np.nan), "chord"),
        (dict(r_ref=np.zeros(2)), "r_ref"),
        (dict(r_ref=[0.0, np.inf, 0.0]), "r_ref"),
        (dict(cd=-np.ones(W_SHAPE)), "cd"),  # drag along -v: before, accepted (thrust)
    ],
)
def test_wind_axis_bad_inputs(kw, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        A.WindAxisTables(**_wind_args(**kw))


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: A.ConstantDrag(-0.1, 1.0), "cd"),
        (lambda: A.ConstantDrag(0.1, -1.0), "area"),
        (lambda: A.ConstantDrag(np.nan, 1.0), "cd"),
        (lambda: A.RateDamping(-1.0, B, C, CLP, CMQ, CNR), "area"),
        (lambda: A.RateDamping(S, 0.0, C, CLP, CMQ, CNR), "span"),
        (lambda: A.RateDamping(S, B, -C, CLP, CMQ, CNR), "chord"),
        (lambda: A.RateDamping(S, B, C, np.nan, CMQ, CNR), "clp"),
        (lambda: A.RateDamping(S, B, C, CLP, CMQ, np.inf), "cnr"),
        (lambda: A.RateDamping(S, B, C, CLP, CMQ, CNR, v_min=0.0), "v_min"),
    ],
)
def test_simple_models_bad_inputs(make, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        make()


def test_composite_bad_inputs():
    with pytest.raises(ValueError, match="CompositeAerodynamics"):
        A.CompositeAerodynamics()
    with pytest.raises(ValueError, match="CompositeAerodynamics"):
        A.CompositeAerodynamics(A.ConstantDrag(0.3, 1.0), "drag")


# --- jit / vmap / grad -----------------------------------------------------------------------


def _all_models():
    return {
        "drag": A.ConstantDrag(0.4, 2.0),
        "damping": A.RateDamping(S, B, C, CLP, CMQ, CNR),
        "axisymmetric": _axisym(np.array([-24.0, -26.0, -25.0])),
        "wind": _wind_model(_random_tables(), (-3.0, 0.0, 0.0)),
        "composite": A.CompositeAerodynamics(
            A.ConstantDrag(0.4, 2.0), A.RateDamping(S, B, C, CLP, CMQ, CNR)
        ),
    }


@pytest.mark.parametrize("name", list(_all_models()))
def test_jit_vmap_grad_through_models(name):
    model = _all_models()[name]
    rate = jnp.array([0.1, -0.05, 0.02])
    cg = jnp.array([-20.0, 0.0, 0.0])

    def total(model, v):
        f, m = model.loads(A.air_data(v, RHO, SOUND, rate, rate), cg)
        return jnp.concatenate([f, m])

    vs = jnp.asarray([_v_axisym(mach, at, c) for mach, at, c in RNG.uniform(0.3, 2.5, (5, 3))])
    vs = vs.at[0].set(0.0)  # one sample at rest
    batched = eqx.filter_jit(jax.vmap(total, in_axes=(None, 0)))(model, vs)
    single = eqx.filter_jit(total)
    eager = np.stack([np.asarray(single(model, v)) for v in vs])
    np.testing.assert_allclose(batched, eager, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(batched[0], np.zeros(6))
    # Gradients w.r.t. the velocity (including at rest) and the model's parameters.
    jac = eqx.filter_jit(jax.vmap(jax.jacobian(total, argnums=1), in_axes=(None, 0)))(model, vs)
    assert np.all(np.isfinite(jac))
    grads = eqx.filter_jit(eqx.filter_grad(lambda m, v: jnp.sum(total(m, v) ** 2)))(model, vs[2])
    leaves = jax.tree_util.tree_leaves(eqx.filter(grads, eqx.is_inexact_array))
    assert leaves and all(np.all(np.isfinite(x)) for x in leaves)
    assert any(np.any(np.asarray(x) != 0) for x in leaves)
