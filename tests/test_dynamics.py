"""Tests of launchjax.dynamics (the 6DOF vector field) and launchjax.initial (initial states).

References are closed forms computed with numpy, independently of the package: inverse-square
gravity, the Hamilton product and Rodrigues rotation matrices, the variable-mass Euler
equation J w' = M - w x J w - J_dot w, the logistic decay of |q| under the stabilising term,
and WGS 84 / NED geometry at simple points.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax  # noqa: F401  (turns on float64)
from launchjax.constants import WGS84_A, WGS84_MU, WGS84_OMEGA
from launchjax.dynamics import QUATERNION_GAIN, FlightState, diagnostics, evaluate
from launchjax.environment import Environment
from launchjax.initial import initial_state
from launchjax.massprops import AbstractMassProperties, LinearMassProperties
from launchjax.vehicle import AbstractVehicle, Loads, RigidBody
from launchjax.wind import DirectionalWindProfile

RNG = np.random.default_rng(11)

_evaluate = eqx.filter_jit(evaluate)
_initial_state = eqx.filter_jit(initial_state)


def evaluate_jit(t, y, vehicle, env):
    # Time as an array so that each new time does not recompile (filter_jit makes Python
    # floats static).
    return _evaluate(jnp.asarray(t, dtype=float), y, vehicle, env)


def initial_state_jit(env, *, rates_relative_to="inertial", t0=0.0, **kw):
    kw = {k: jnp.asarray(v, dtype=float) for k, v in kw.items()}
    return _initial_state(
        env, rates_relative_to=rates_relative_to, t0=jnp.asarray(t0, dtype=float), **kw
    )


class _KnownLoads(AbstractVehicle):
    """A vehicle with prescribed body-axis force, moment about the CG and mass flow, whose
    CG and inertia come from a mass-properties model (J_dot = dJ/dm m_dot from it)."""

    massprops: AbstractMassProperties
    force: jax.Array
    moment: jax.Array
    m_dot: jax.Array

    def cg(self, m, phase=0):
        return self.massprops.cg(m)

    def inertia(self, m, phase=0):
        return self.massprops.inertia(m)

    def mass0(self):
        return jnp.asarray(1.0)

    def loads(self, t, state, cond, cg_b, phase=0):
        zero = jnp.zeros(3)
        return Loads(
            force_b=self.force,
            moment_b=self.moment,
            m_dot=self.m_dot,
            extra_dot=jax.tree.map(jnp.zeros_like, state.extra),
            aero_force_b=zero,
            aero_moment_b=zero,
            thrust_b=zero,
            gimbal=jnp.zeros(2),
        )


def _hamilton(p, q):
    p0, pv, q0, qv = p[0], np.asarray(p[1:]), q[0], np.asarray(q[1:])
    return np.concatenate([[p0 * q0 - pv @ qv], p0 * qv + q0 * pv + np.cross(pv, qv)])


def _rodrigues(axis, angle):
    """Active rotation matrix by `angle` about unit `axis` (= C_ib of q = [cos, sin n])."""
    n = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def _quat(axis, angle):
    n = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * n])


def _state(r, v, q, w, m):
    return FlightState(
        r_i=jnp.asarray(r, float),
        v_i=jnp.asarray(v, float),
        q_ib=jnp.asarray(q, float),
        w_b=jnp.asarray(w, float),
        m=jnp.asarray(m, float),
    )


SPHERE = Environment.spherical(omega=0.0)  # WGS 84 radius, inverse-square gravity (WGS 84 mu)


# --- translational equation ------------------------------------------------------------------


def test_rigid_body_at_rest_on_non_rotating_sphere():
    r_hat = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    r = (WGS84_A + 10.0) * r_hat
    y = _state(r, np.zeros(3), [1.0, 0.0, 0.0, 0.0], np.zeros(3), 1000.0)
    dy, diag = evaluate_jit(0.0, y, RigidBody(1000.0, [10.0, 20.0, 30.0]), SPHERE)
    np.testing.assert_array_equal(dy.r_i, np.zeros(3))
    np.testing.assert_allclose(dy.v_i, -WGS84_MU * r / np.linalg.norm(r) ** 3, rtol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(dy.v_i), WGS84_MU / (WGS84_A + 10.0) ** 2)
    np.testing.assert_array_equal(dy.w_b, np.zeros(3))
    np.testing.assert_array_equal(dy.q_ib, np.zeros(4))
    assert float(dy.m) == 0.0
    np.testing.assert_allclose(diag.altitude, 10.0, atol=1e-7)
    assert float(diag.air.airspeed) == 0.0


def test_position_derivative_is_velocity_and_force_is_rotated_into_eci():
    axis, angle = np.array([1.0, 2.0, -0.5]), 0.7
    force_b = np.array([5.0e5, -2.0e3, 1.0e3])
    mass = 2.0e4
    vehicle = _KnownLoads(
        LinearMassProperties(1.0e4, 3.0e4, np.zeros(3), np.zeros(3), [1.0, 2.0, 2.0], [2, 4, 4]),
        jnp.asarray(force_b),
        jnp.zeros(3),
        jnp.asarray(0.0),
    )
    r = np.array([WGS84_A + 5e4, 1e3, -2e3])
    v = np.array([120.0, 7500.0, -30.0])
    y = _state(r, v, _quat(axis, angle), np.zeros(3), mass)
    dy, diag = evaluate_jit(3.0, y, vehicle, SPHERE)
    np.testing.assert_array_equal(dy.r_i, v)
    c_ib = _rodrigues(axis, angle)
    np.testing.assert_allclose(diag.dcm_ib, c_ib, atol=1e-15)
    g = -WGS84_MU * r / np.linalg.norm(r) ** 3
    np.testing.assert_allclose(dy.v_i, c_ib @ force_b / mass + g, rtol=1e-13)


# --- quaternion kinematics -------------------------------------------------------------------


def test_quaternion_derivative_unit_and_non_unit():
    w = np.array([0.2, -0.4, 0.9])
    q_unit = _quat([0.3, 0.1, -1.0], 1.1)
    vehicle = RigidBody(1.0, [1.0, 1.0, 1.0])
    r = [WGS84_A + 1e5, 0.0, 0.0]
    dy, _ = evaluate_jit(0.0, _state(r, np.zeros(3), q_unit, w, 1.0), vehicle, SPHERE)
    np.testing.assert_allclose(dy.q_ib, 0.5 * _hamilton(q_unit, [0.0, *w]), rtol=1e-14, atol=1e-16)
    # Non-unit q: the stabilising term k (1 - |q|^2) q is added, radial, so it changes only |q|.
    q = 1.02 * q_unit
    dy, _ = evaluate_jit(0.0, _state(r, np.zeros(3), q, w, 1.0), vehicle, SPHERE)
    n2 = q @ q
    expected = 0.5 * _hamilton(q, [0.0, *w]) + QUATERNION_GAIN * (1.0 - n2) * q
    np.testing.assert_allclose(dy.q_ib, expected, rtol=1e-14, atol=1e-16)
    # d|q|^2/dt = 2 q . q_dot = 2 k (1 - |q|^2) |q|^2 < 0 for |q| > 1.
    np.testing.assert_allclose(
        2.0 * q @ np.asarray(dy.q_ib), 2.0 * QUATERNION_GAIN * (1.0 - n2) * n2, rtol=1e-12
    )
    assert QUATERNION_GAIN > 0


def test_quaternion_norm_converges_and_attitude_is_exact():
    """RK4 on the vector field: |q|^2 follows the logistic law, q/|q| the exact rotation."""
    w = np.array([0.3, 0.5, -0.2])  # constant: spherical inertia, no moment
    q0_hat = _quat([1.0, 0.0, 1.0], 0.4)
    n0 = 1.05
    vehicle = RigidBody(1.0, [2.0, 2.0, 2.0])
    y0 = _state([WGS84_A + 1e5, 0.0, 0.0], np.zeros(3), n0 * q0_hat, w, 1.0)
    dt, steps = 0.01, 300

    @jax.jit
    def integrate(y0):
        def f(q):
            return evaluate(0.0, eqx.tree_at(lambda s: s.q_ib, y0, q), vehicle, SPHERE)[0].q_ib

        def step(q, _):
            k1 = f(q)
            k2 = f(q + 0.5 * dt * k1)
            k3 = f(q + 0.5 * dt * k2)
            k4 = f(q + dt * k3)
            return q + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), None

        return jax.lax.scan(step, y0.q_ib, None, length=steps)[0]

    q_end = np.asarray(integrate(y0))
    t = dt * steps
    k = QUATERNION_GAIN
    n2_exact = 1.0 / (1.0 + (1.0 / n0**2 - 1.0) * np.exp(-2.0 * k * t))
    np.testing.assert_allclose(q_end @ q_end, n2_exact, rtol=1e-9)
    assert abs(q_end @ q_end - 1.0) < 0.1 * (n0**2 - 1.0)
    speed = np.linalg.norm(w)
    q_exact = _hamilton(q0_hat, _quat(w, speed * t))
    np.testing.assert_allclose(q_end / np.linalg.norm(q_end), q_exact, atol=1e-10)


# --- rotational equation ---------------------------------------------------------------------

J_EMPTY = np.array([[2.0e3, 10.0, -5.0], [10.0, 3.0e4, 20.0], [-5.0, 20.0, 3.1e4]])
J_FULL = np.array([[6.0e3, 40.0, 15.0], [40.0, 1.2e5, -30.0], [15.0, -30.0, 1.25e5]])
M_EMPTY, M_FULL = 2.0e3, 1.2e4


def _variable_mass_vehicle(moment, m_dot):
    mp = LinearMassProperties(M_EMPTY, M_FULL, [-5.0, 0.0, 0.0], [-3.0, 0.0, 0.0], J_EMPTY, J_FULL)
    return _KnownLoads(mp, jnp.zeros(3), jnp.asarray(moment, float), jnp.asarray(m_dot, float))


def test_rotational_equation_with_inertia_rate():
    moment = np.array([150.0, -2.0e3, 900.0])
    m_dot = -40.0
    w = np.array([0.3, -0.2, 0.5])
    m = 7.3e3
    s = (m - M_EMPTY) / (M_FULL - M_EMPTY)
    j = J_EMPTY + s * (J_FULL - J_EMPTY)
    j_dot = (J_FULL - J_EMPTY) / (M_FULL - M_EMPTY) * m_dot
    expected = np.linalg.solve(j, moment - np.cross(w, j @ w) - j_dot @ w)

    y = _state([WGS84_A + 2e4, 0.0, 0.0], np.zeros(3), _quat([0, 1, 0], 0.3), w, m)
    dy, diag = evaluate_jit(0.0, y, _variable_mass_vehicle(moment, m_dot), SPHERE)
    np.testing.assert_allclose(dy.w_b, expected, rtol=1e-12)
    np.testing.assert_allclose(diag.inertia_b, j, rtol=1e-14)
    np.testing.assert_allclose(diag.cg_b, [-5.0 + 2.0 * s, 0.0, 0.0], rtol=1e-14)
    assert float(dy.m) == m_dot
    # The -J_dot w term is present: without mass flow the answer differs by J^-1 J_dot w.
    dy0, _ = evaluate_jit(0.0, y, _variable_mass_vehicle(moment, 0.0), SPHERE)
    np.testing.assert_allclose(
        np.asarray(dy.w_b) - np.asarray(dy0.w_b), -np.linalg.solve(j, j_dot @ w), rtol=1e-10
    )
    assert np.linalg.norm(np.linalg.solve(j, j_dot @ w)) > 1e-5


def test_torque_free_principal_axis_spin_is_steady():
    w = np.array([0.0, 0.0, 1.3])
    mp = LinearMassProperties(
        M_EMPTY, M_FULL, np.zeros(3), np.zeros(3), [1e3, 2e3, 3e3], [2e3, 4e3, 5e3]
    )
    vehicle = _KnownLoads(mp, jnp.zeros(3), jnp.zeros(3), jnp.asarray(0.0))
    y = _state([WGS84_A, 0.0, 0.0], np.zeros(3), [1.0, 0, 0, 0], w, 5e3)
    dy, _ = evaluate_jit(0.0, y, vehicle, SPHERE)
    np.testing.assert_allclose(dy.w_b, np.zeros(3), atol=1e-15)


# --- initial_state ---------------------------------------------------------------------------

WGS84_ENV = Environment.wgs84()


def test_initial_state_yaw_90_points_east_at_lat_lon_zero():
    y = initial_state_jit(
        WGS84_ENV, latitude=0.0, longitude=0.0, altitude=0.0, mass=1.0,
        euler_ned=(np.pi / 2, 0.0, 0.0),
    )  # fmt: skip
    np.testing.assert_allclose(y.r_i, [WGS84_A, 0.0, 0.0], rtol=1e-15)
    c_ib = np.asarray(jax.jit(_dcm)(y.q_ib))
    # Body x east (ECEF +y), body y south (-z), body z down (-x).
    np.testing.assert_allclose(c_ib, [[0, 0, -1], [1, 0, 0], [0, -1, 0]], atol=1e-15)
    # Pitch 90 deg: the vehicle on the pad, body x = local Up = ECEF +x.
    y = initial_state_jit(
        WGS84_ENV, latitude=0.0, longitude=0.0, altitude=0.0, mass=1.0,
        euler_ned=(0.0, np.pi / 2, 0.0),
    )  # fmt: skip
    np.testing.assert_allclose(np.asarray(jax.jit(_dcm)(y.q_ib))[:, 0], [1, 0, 0], atol=1e-15)


def _dcm(q):
    from launchjax.quaternion import dcm_from_quat

    return dcm_from_quat(q)


def test_initial_state_pad_up_at_a_site_and_time():
    lat, lon, t0 = np.deg2rad(28.5), np.deg2rad(-80.6), 1234.0
    y = initial_state_jit(
        WGS84_ENV, latitude=lat, longitude=lon, altitude=0.0, mass=5e5,
        euler_ned=(np.deg2rad(90.0), np.deg2rad(90.0), 0.0), t0=t0,
    )  # fmt: skip
    angle = WGS84_OMEGA * t0
    c_ie = np.array(
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    up_e = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
    c_ib = np.asarray(jax.jit(_dcm)(y.q_ib))
    np.testing.assert_allclose(c_ib[:, 0], c_ie @ up_e, atol=1e-14)
    # Geodetic position on the ellipsoid: N (cos lat cos lon, cos lat sin lon, (1 - e2) sin lat).
    e2 = (2 - 1 / 298.257223563) / 298.257223563
    n = WGS84_A / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    r_e = n * np.array(
        [np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), (1 - e2) * np.sin(lat)]
    )
    np.testing.assert_allclose(y.r_i, c_ie @ r_e, rtol=1e-14)
    # At rest on the Earth: v_i = omega_E x r_i.
    np.testing.assert_allclose(y.v_i, np.cross([0, 0, WGS84_OMEGA], c_ie @ r_e), rtol=1e-13)
    assert float(y.m) == 5e5


def test_initial_state_at_rest_relative_to_earth():
    lat, lon = np.deg2rad(-33.0), np.deg2rad(151.0)
    kw = dict(latitude=lat, longitude=lon, altitude=12.0, mass=1e3, euler_ned=(0.4, 0.3, -0.2))
    y = initial_state_jit(WGS84_ENV, rates_relative_to="earth", **kw)
    c_ib = np.asarray(jax.jit(_dcm)(y.q_ib))
    np.testing.assert_allclose(y.w_b, c_ib.T @ [0, 0, WGS84_OMEGA], rtol=1e-12, atol=1e-20)
    # The default ("inertial") with zero rates gives zero inertial rate instead.
    y_in = initial_state_jit(WGS84_ENV, **kw)
    np.testing.assert_array_equal(y_in.w_b, np.zeros(3))
    # Given Earth-relative rates add to the Earth rate.
    pqr = np.array([0.01, -0.02, 0.03])
    y2 = initial_state_jit(WGS84_ENV, rates_relative_to="earth", body_rates=pqr, **kw)
    np.testing.assert_allclose(y2.w_b, pqr + c_ib.T @ [0, 0, WGS84_OMEGA], rtol=1e-12)
    # Air data at this state: no airspeed and no rate relative to the air (the Earth).
    _, diag = evaluate_jit(0.0, y, RigidBody(1e3, [1.0, 2.0, 3.0]), WGS84_ENV)
    np.testing.assert_allclose(diag.air.w_air_b, np.zeros(3), atol=1e-18)
    np.testing.assert_allclose(diag.air.v_air_b, np.zeros(3), atol=1e-9)


def test_initial_state_ned_velocity_and_euler_round_trip_through_diagnostics():
    lat, lon, h, t0 = np.deg2rad(34.6), np.deg2rad(-120.6), 1500.0, 77.0
    v_ned = np.array([120.0, -45.0, -300.0])
    euler = np.array([np.deg2rad(-20.0), np.deg2rad(65.0), np.deg2rad(10.0)])
    y = initial_state_jit(
        WGS84_ENV, latitude=lat, longitude=lon, altitude=h, mass=2e4,
        velocity_ned=v_ned, euler_ned=euler, t0=t0,
    )  # fmt: skip
    _, diag = evaluate_jit(t0, y, RigidBody(2e4, [1.0, 2.0, 3.0]), WGS84_ENV)
    # v_i -> v_e (Earth-relative, ECEF axes) -> NED, the Trajectory channels' conversion.
    np.testing.assert_allclose(np.asarray(diag.dcm_ne) @ np.asarray(diag.v_e), v_ned, atol=1e-9)
    np.testing.assert_allclose([diag.latitude, diag.longitude], [lat, lon], rtol=0, atol=1e-12)
    # The altitude went through ECI and back: a few ulps of |r| = 6.4e6 m (9.3e-10 m) each way
    # (measured 0 and 1.9e-9 m with XLA's two CPU kernel generators).
    assert float(diag.altitude) == pytest.approx(h, abs=1e-8)
    # Attitude: C_nb = C_ne C_ei C_ib, and its 3-2-1 angles by hand.
    angle = WGS84_OMEGA * t0
    c_ei = np.array(
        [[np.cos(angle), np.sin(angle), 0], [-np.sin(angle), np.cos(angle), 0], [0, 0, 1]]
    )
    c_nb = np.asarray(diag.dcm_ne) @ c_ei @ np.asarray(diag.dcm_ib)
    psi = np.arctan2(c_nb[1, 0], c_nb[0, 0])
    theta = -np.arcsin(c_nb[2, 0])
    phi = np.arctan2(c_nb[2, 1], c_nb[2, 2])
    np.testing.assert_allclose([psi, theta, phi], euler, atol=1e-12)


def test_initial_state_under_jit_and_vmap():
    lats = jnp.deg2rad(jnp.array([0.0, 30.0, -60.0]))

    @jax.jit
    def batch(lats):
        return jax.vmap(
            lambda lat: initial_state(
                WGS84_ENV, latitude=lat, longitude=0.3, altitude=0.0, mass=1.0
            )
        )(lats)

    ys = batch(lats)
    assert ys.r_i.shape == (3, 3)
    np.testing.assert_allclose(np.linalg.norm(ys.q_ib, axis=-1), 1.0, rtol=1e-14)


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(latitude=np.deg2rad(100.0)), "latitude"),
        (dict(latitude=-np.deg2rad(90.001)), "latitude"),
        (dict(latitude=np.nan), "latitude"),
        (dict(altitude=np.nan), "altitude"),
        (dict(longitude=np.inf), "longitude"),
        (dict(mass=0.0), "mass"),
        (dict(velocity_ned=(0.0, np.nan, 0.0)), "velocity_ned"),
        (dict(euler_ned=(np.inf, 0.0, 0.0)), "euler_ned"),
        (dict(rates_relative_to="body"), "rates_relative_to"),
    ],
)
def test_initial_state_bad_inputs(kw, name):
    args = dict(latitude=0.1, longitude=0.2, altitude=0.0, mass=1.0)
    args.update(kw)
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        initial_state(WGS84_ENV, **args)


def test_euler_angles_relative_to_the_launch_site_frame():
    """The `*_site_rad` channels: 3-2-1 angles of C_gb = C_ge(site) C_ei(t) C_ib, the site's
    Up-East-North frame fixed to the Earth at the first row; against scipy's decomposition of
    the matrix built here from seed eq. (2) and the NED angles."""
    from scipy.spatial.transform import Rotation

    from launchjax.launch_site import LaunchSite
    from launchjax.trajectory import channels

    lat0, lon0, azimuth = np.deg2rad(28.5), np.deg2rad(-80.6), np.deg2rad(72.0)
    site = LaunchSite(lat0, lon0, 3.0, azimuth)
    body = RigidBody(2e4, [1.0, 2.0, 3.0])
    lat2, lon2 = np.deg2rad(29.1), np.deg2rad(-79.2)
    euler2 = np.deg2rad([80.0, 35.0, -12.0])
    ts = np.array([0.0, 5000.0, 300.0])
    rows = [
        site.initial_state(WGS84_ENV, body, ts[0]),
        site.initial_state(WGS84_ENV, body, ts[1]),  # the Earth turned 21 deg: same angles
        initial_state_jit(
            WGS84_ENV, latitude=lat2, longitude=lon2, altitude=4e4, mass=2e4,
            euler_ned=euler2, t0=ts[2],
        ),
    ]  # fmt: skip
    ys = jax.tree.map(lambda *a: jnp.stack(a), *rows)
    ts = jnp.asarray(ts)
    ch = jax.jit(lambda ts, ys: channels(ts, ys, diagnostics(ts, ys, body, WGS84_ENV), WGS84_ENV))(
        ts, ys
    )
    got = np.stack([ch[f"{k}_site_rad"] for k in ("yaw", "pitch", "roll")], axis=-1)

    def c_ge(lat, lon):  # seed eq. (2): rows Up, East, North
        sp, cp, sl, cl = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
        return np.array([[cp * cl, cp * sl, sp], [-sl, cl, 0.0], [-sp * cl, -sp * sl, cp]])

    c_gn = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])  # Up = -Down
    c_ne2 = c_gn.T @ c_ge(lat2, lon2)
    c_nb2 = Rotation.from_euler("ZYX", euler2).as_matrix()
    c_gb2 = c_ge(lat0, lon0) @ c_ne2.T @ c_nb2
    want2 = Rotation.from_matrix(c_gb2).as_euler("ZYX")
    np.testing.assert_allclose(got[:2], [[0.0, 0.0, -azimuth]] * 2, atol=1e-12)
    np.testing.assert_allclose(got[2], want2, atol=1e-12)
    # The NED angles of the same rows: the pad's (A, 90 deg, 0) is gimbal lock, so only pitch.
    np.testing.assert_allclose(ch["pitch_rad"][:2], np.pi / 2, atol=1e-7)
    np.testing.assert_allclose(
        [ch["yaw_rad"][2], ch["pitch_rad"][2], ch["roll_rad"][2]], euler2, atol=1e-12
    )


def test_every_channel_has_finite_derivatives_at_rest_on_the_earth():
    """A body at rest on the rotating Earth (the pad): the derivatives of every output channel
    w.r.t. the state are finite (before: speed_earth_m_s's norm gave NaN, and through a
    whole-grid channel, NaN in a loss on any other row)."""
    from launchjax.trajectory import channels

    body = RigidBody(2e4, [1.0, 2.0, 3.0])
    rest = initial_state_jit(
        WGS84_ENV, rates_relative_to="earth", latitude=0.5, longitude=0.3, altitude=0.0,
        mass=2e4, euler_ned=(1.0, 1.5, 0.0),
    )  # fmt: skip
    ys = jax.tree.map(lambda a: jnp.stack([a, a]), rest)
    ts = jnp.array([0.0, 1.0])

    def total(v_i):
        y = eqx.tree_at(lambda s: s.v_i, ys, v_i)
        ch = channels(ts, y, diagnostics(ts, y, body, WGS84_ENV), WGS84_ENV)
        return {k: jnp.sum(v) for k, v in ch.items() if jnp.issubdtype(v.dtype, jnp.floating)}

    grads = jax.jit(jax.jacrev(total))(ys.v_i)
    bad = [k for k, g in grads.items() if not np.all(np.isfinite(np.asarray(g)))]
    assert not bad, bad


WIND = DirectionalWindProfile([0.0, 5e3, 2e4], [5.0, 30.0, 10.0], direction_from=4.4)


def test_environment_geodetic_of_an_eci_position_against_pyproj():
    """`Environment.geodetic(t, r_i)`: latitude, longitude and height of an ECI position at
    time t. The reference: PROJ's WGS 84 geographic -> geocentric transform of the point,
    turned into ECI by adding the Earth's rotation angle angle0 + omega t to its longitude."""
    import pyproj  # a test dependency (tests/test_frames.py)

    env = Environment.wgs84(angle0=1.3)
    lat = np.deg2rad([28.5, -45.0, 80.0, 0.0])
    lon = np.deg2rad([-80.6, 170.0, 12.0, -179.0])
    h = np.array([0.0, 1.2e4, 4e5, 250.0])
    x, y, z = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True).transform(
        np.rad2deg(lon), np.rad2deg(lat), h
    )
    geodetic = jax.jit(lambda t, r_i: env.geodetic(t, r_i))
    for k, t in enumerate([0.0, 61.5, 3600.0, 86164.1]):
        angle = 1.3 + WGS84_OMEGA * t
        rho = np.hypot(x[k], y[k])
        r_i = np.array([rho * np.cos(lon[k] + angle), rho * np.sin(lon[k] + angle), z[k]])
        lat_k, lon_k, h_k = (float(v) for v in geodetic(t, jnp.asarray(r_i)))
        assert lat_k == pytest.approx(lat[k], abs=1e-12)
        assert np.angle(np.exp(1j * (lon_k - lon[k]))) == pytest.approx(0.0, abs=1e-12)
        assert h_k == pytest.approx(h[k], abs=1e-6)


@pytest.mark.parametrize(
    "env",
    [Environment.wgs84(wind=WIND, angle0=1.3), Environment.flat(g=9.8, wind=WIND)],
    ids=["wgs84", "flat"],
)
def test_conditions_in_eci_equal_the_ecef_route(env):
    """The vector field takes the height, latitude and local axes from the ECI position without
    the Earth's rotation angle (`Environment.local_level`); they equal the ECEF route's:
    C_ni = C_ne C_ei, v_rel_i = C_ie v_e, and latitude and height of r_e."""
    from launchjax.dynamics import conditions

    t = 4321.0
    c_ei = np.asarray(env.dcm_ei(t))
    r_e = np.asarray(env.shape.ecef(0.61, -1.9, 8000.0))
    y = _state(c_ei.T @ r_e, [300.0, -150.0, 900.0], _quat([1, 2, 3], 0.7), [0.1, 0, 0], 5e4)
    cond = jax.jit(conditions)(jnp.asarray(t), y, env)
    lat, lon, h = env.shape.geodetic(r_e)
    np.testing.assert_allclose([cond.latitude, cond.longitude], [lat, lon], rtol=0, atol=1e-15)
    assert float(cond.altitude) == pytest.approx(float(h), abs=1e-8)
    c_ne = np.asarray(env.shape.dcm_ne(lat, lon))
    np.testing.assert_allclose(cond.dcm_ni, c_ne @ c_ei, rtol=0, atol=1e-15)
    np.testing.assert_allclose(cond.dcm_ne, c_ne, rtol=0, atol=1e-15)
    v_rel_i = np.asarray(y.v_i) - np.cross(np.asarray(env.omega_i()), np.asarray(y.r_i))
    np.testing.assert_allclose(cond.v_rel_i, v_rel_i, rtol=1e-15, atol=0)
    np.testing.assert_allclose(cond.v_e, c_ei @ v_rel_i, rtol=1e-14, atol=1e-12)
    # The air-relative velocity: the wind from NED through C_en and C_ie.
    wind_i = c_ei.T @ c_ne.T @ np.asarray(env.wind.velocity_ned(h, t))
    v_air_b = np.asarray(cond.dcm_ib).T @ (v_rel_i - wind_i)
    np.testing.assert_allclose(cond.air.v_air_b, v_air_b, rtol=1e-14, atol=1e-12)
    if env.shape.axisymmetric:
        # ... and, on the ellipsoid, the air data holds no sine or cosine of the angle.
        hlo = (
            jax.jit(lambda t, y: conditions(t, y, env).air)
            .lower(jnp.asarray(t), y)
            .compile()
            .as_text()
        )
        assert " sine(" not in hlo and " cosine(" not in hlo
