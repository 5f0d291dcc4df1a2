"""Tests of launchjax.wind: values, conventions, frame rotation, and JAX transforms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax  # noqa: F401  (turns on float64)
from launchjax.wind import AbstractWind, ConstantWind, LinearShearWind, NoWind, WindProfile

ALT = np.array([0.0, 1000.0, 5000.0, 12000.0])
V_NED = np.array(
    [[1.0, 2.0, 0.0], [3.0, -2.0, 0.5], [10.0, 20.0, 0.0], [4.0, 40.0, -1.0]], dtype=float
)


def test_no_wind_is_exactly_zero_with_finite_gradients():
    w = NoWind()
    v = w.velocity_ned(jnp.array([0.0, 1e4, 5e4]), 3.0)
    assert v.shape == (3, 3) and v.dtype == jnp.float64
    np.testing.assert_array_equal(v, 0.0)
    np.testing.assert_array_equal(w.velocity_ecef(0.4, -1.2, 1000.0, 2.0), np.zeros(3))

    def speed2(lat, lon, h, t):
        return jnp.sum(w.velocity_ecef(lat, lon, h, t) ** 2)

    grads = jax.grad(speed2, argnums=(0, 1, 2, 3))(0.4, -1.2, 1000.0, 2.0)
    assert all(np.isfinite(g) and g == 0.0 for g in grads)
    jac = jax.jacfwd(lambda h: w.velocity_ecef(0.4, -1.2, h))(1000.0)
    np.testing.assert_array_equal(jac, 0.0)


def test_constant_wind_values_and_broadcasting():
    w = ConstantWind([3.0, -4.0, 0.5])
    np.testing.assert_array_equal(w.velocity_ned(123.0), [3.0, -4.0, 0.5])
    v = w.velocity_ned(jnp.linspace(0.0, 1e4, 4), jnp.zeros((2, 1)))
    assert v.shape == (2, 4, 3)
    np.testing.assert_array_equal(v, np.broadcast_to([3.0, -4.0, 0.5], (2, 4, 3)))
    assert isinstance(w, AbstractWind)


def test_profile_values_at_knots_between_and_clamped():
    w = WindProfile(ALT, V_NED)
    np.testing.assert_allclose(w.velocity_ned(ALT), V_NED, rtol=0, atol=1e-15)
    np.testing.assert_allclose(w.velocity_ned(500.0), 0.5 * (V_NED[0] + V_NED[1]))
    np.testing.assert_allclose(w.velocity_ned(2000.0), 0.75 * V_NED[1] + 0.25 * V_NED[2])
    np.testing.assert_allclose(w.velocity_ned(-300.0), V_NED[0])  # below: first row
    np.testing.assert_allclose(w.velocity_ned(8.0e4), V_NED[-1])  # above: last row
    assert w.velocity_ned(jnp.zeros((5, 2))).shape == (5, 2, 3)
    # independent reference: numpy's interp, column by column (it also clamps)
    h = np.linspace(-1e3, 2e4, 101)
    want = np.stack([np.interp(h, ALT, V_NED[:, k]) for k in range(3)], axis=-1)
    np.testing.assert_allclose(w.velocity_ned(h), want, rtol=1e-14, atol=1e-14)


def test_profile_smoothing_is_c1_and_linear_away_from_knots():
    lin, smooth = WindProfile(ALT, V_NED), WindProfile(ALT, V_NED, smoothing=200.0)
    far = jnp.array([300.0, 3000.0, 8000.0])
    np.testing.assert_allclose(smooth.velocity_ned(far), lin.velocity_ned(far), rtol=1e-14)
    d = jax.jacfwd(smooth.velocity_ned)
    np.testing.assert_allclose(d(1000.0 - 1e-6), d(1000.0 + 1e-6), rtol=1e-6, atol=1e-9)


def test_from_speed_direction_meteorological_convention():
    alt = np.array([0.0, 1e3])
    # from the west (270 deg) -> air moves east
    w = WindProfile.from_speed_direction(alt, 10.0, 270.0)
    np.testing.assert_allclose(w.velocity_ned(500.0), [0.0, 10.0, 0.0], atol=1e-12)
    cases = {0.0: [-7.0, 0.0, 0.0], 90.0: [0.0, -7.0, 0.0], 180.0: [7.0, 0.0, 0.0]}
    for direction, want in cases.items():
        w = WindProfile.from_speed_direction(alt, [7.0, 7.0], [direction, direction])
        np.testing.assert_allclose(w.velocity_ned(0.0), want, atol=1e-12)
    # from the south-west at 2 m/s at the ground, from the north at 4 m/s at 1 km
    w = WindProfile.from_speed_direction(alt, [2.0, 4.0], [225.0, 0.0])
    s = np.sqrt(0.5) * 2.0
    np.testing.assert_allclose(w.velocity_ned(0.0), [s, s, 0.0], atol=1e-12)
    np.testing.assert_allclose(w.velocity_ned(1e3), [-4.0, 0.0, 0.0], atol=1e-12)


def test_linear_shear_wind():
    w = LinearShearWind([1.0, 2.0, 0.0], [0.0, 0.01, 0.0], h_ref=100.0)
    np.testing.assert_allclose(w.velocity_ned(100.0), [1.0, 2.0, 0.0])
    np.testing.assert_allclose(w.velocity_ned(1100.0), [1.0, 12.0, 0.0])
    np.testing.assert_allclose(w.velocity_ned(-900.0), [1.0, -8.0, 0.0])  # unclamped
    np.testing.assert_allclose(jax.jacfwd(w.velocity_ned)(5e3), [0.0, 0.01, 0.0])
    assert w.velocity_ned(jnp.ones(4), jnp.ones((3, 1))).shape == (3, 4, 3)


def test_winds_given_in_up_east_north_components():
    # [v_U, v_E, v_N] = [-v_D, v_E, v_N]; checked against the local axes' ECEF directions.
    lat, lon = np.deg2rad(-5.2), np.deg2rad(52.8)
    v_uen = np.array([1.5, -4.0, 3.0])
    w = ConstantWind.from_uen(v_uen)
    np.testing.assert_array_equal(w.v_ned, [3.0, -4.0, -1.5])
    np.testing.assert_array_equal(w.velocity_uen(7e3), v_uen)
    sp, cp, sl, cl = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    up, east, north = [cp * cl, cp * sl, sp], [-sl, cl, 0.0], [-sp * cl, -sp * sl, cp]
    v_e = np.asarray(w.velocity_ecef(lat, lon, 0.0))
    np.testing.assert_allclose([v_e @ up, v_e @ east, v_e @ north], v_uen, rtol=1e-14)
    table = np.array([[0.0, 1.0, 2.0], [-1.0, 5.0, -3.0]])
    p = WindProfile.from_uen(ALT[:2], table)
    np.testing.assert_array_equal(p.velocity_uen(ALT[1]), table[1])
    np.testing.assert_allclose(p.velocity_uen(0.5 * (ALT[0] + ALT[1])), table.mean(axis=0))
    s = LinearShearWind.from_uen([2.0, 0.0, 1.0], [1e-3, 0.0, -1e-2], h_ref=100.0)
    np.testing.assert_allclose(s.velocity_uen(1100.0), [3.0, 0.0, -9.0])
    np.testing.assert_allclose(s.velocity_ned(1100.0), [-9.0, 0.0, -3.0])


def test_ecef_rotation_at_lat_lon_zero():
    # At lat = lon = 0: North = ECEF +z, East = +y, Down = -x.
    for v_ned, want in (
        ([1.0, 0, 0], [0, 0, 1.0]),
        ([0, 1.0, 0], [0, 1.0, 0]),
        ([0, 0, 1.0], [-1.0, 0, 0]),
    ):
        v = ConstantWind(v_ned).velocity_ecef(0.0, 0.0, 1000.0)
        np.testing.assert_allclose(v, want, atol=1e-15)


def test_ecef_rotation_general_point():
    lat, lon = np.deg2rad(28.5), np.deg2rad(-80.6)
    v_ned = np.array([3.0, -4.0, 1.5])
    v_e = np.asarray(ConstantWind(v_ned).velocity_ecef(lat, lon, 0.0))
    sp, cp, sl, cl = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    north = np.array([-sp * cl, -sp * sl, cp])
    east = np.array([-sl, cl, 0.0])
    up = np.array([cp * cl, cp * sl, sp])  # outward ellipsoid normal
    np.testing.assert_allclose([v_e @ north, v_e @ east, -(v_e @ up)], v_ned, rtol=1e-14)
    # batched positions, one wind
    lats, lons = jnp.linspace(-1.0, 1.0, 5), jnp.linspace(0.0, 3.0, 5)
    vb = ConstantWind(v_ned).velocity_ecef(lats, lons, jnp.zeros(5))
    assert vb.shape == (5, 3)
    np.testing.assert_allclose(np.linalg.norm(vb, axis=-1), np.linalg.norm(v_ned), rtol=1e-14)


def test_jit_vmap_grad():
    w = WindProfile(ALT, V_NED)
    f = jax.jit(lambda m, lat, lon, h: m.velocity_ecef(lat, lon, h))
    np.testing.assert_allclose(f(w, 0.3, 0.2, 2500.0), w.velocity_ecef(0.3, 0.2, 2500.0))
    # dispersed winds: vmap over constructor inputs
    vs = jnp.asarray(np.random.default_rng(0).normal(size=(8, 3)))
    out = jax.vmap(lambda v: ConstantWind(v).velocity_ned(10.0))(vs)
    np.testing.assert_allclose(out, vs)
    tables = jnp.stack([jnp.asarray(V_NED), 2.0 * jnp.asarray(V_NED)])
    out = jax.vmap(lambda t: WindProfile(ALT, t).velocity_ned(500.0))(tables)
    np.testing.assert_allclose(out[1], 2.0 * out[0])
    # gradients with respect to table values and to altitude
    g_tab = jax.grad(lambda t: WindProfile(ALT, t).velocity_ned(500.0)[1])(jnp.asarray(V_NED))
    want = np.zeros_like(V_NED)
    want[0, 1] = want[1, 1] = 0.5
    np.testing.assert_allclose(g_tab, want)
    dvdh = jax.jacfwd(w.velocity_ned)(2000.0)
    np.testing.assert_allclose(dvdh, (V_NED[2] - V_NED[1]) / 4000.0)
    g_speed = jax.grad(
        lambda s: WindProfile.from_speed_direction(ALT, s, 270.0).velocity_ned(0.0)[1]
    )
    np.testing.assert_allclose(g_speed(5.0), 1.0)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: ConstantWind([1.0, 2.0]), "v_ned"),
        (lambda: ConstantWind([[1.0, 2.0, 3.0]]), "v_ned"),
        (lambda: ConstantWind([1.0, np.nan, 3.0]), "v_ned"),
        (lambda: WindProfile([0.0, 1e3, 500.0], np.zeros((3, 3))), "altitudes"),
        (lambda: WindProfile([0.0, 0.0], np.zeros((2, 3))), "altitudes"),
        (lambda: WindProfile([0.0], np.zeros((1, 3))), "altitudes"),
        (lambda: WindProfile([[0.0, 1e3]], np.zeros((2, 3))), "altitudes"),
        (lambda: WindProfile([0.0, np.inf], np.zeros((2, 3))), "altitudes"),
        (lambda: WindProfile([0.0, 1e3], np.zeros((3, 3))), "v_ned"),
        (lambda: WindProfile([0.0, 1e3], np.zeros((2, 2))), "v_ned"),
        (lambda: WindProfile([0.0, 1e3], np.full((2, 3), np.nan)), "v_ned"),
        (lambda: WindProfile([0.0, 1e3, 2e3], np.zeros((3, 3)), smoothing=600.0), "smoothing"),
        (lambda: WindProfile([0.0, 1e3], np.zeros((2, 3)), smoothing=-1.0), "smoothing"),
        (lambda: WindProfile.from_speed_direction([0.0, 1e3], -1.0, 90.0), "speed"),
        (lambda: WindProfile.from_speed_direction([0.0, 1e3], [1.0, 2.0, 3.0], 90.0), "speed"),
        (lambda: WindProfile.from_speed_direction([0.0, 1e3], 1.0, [90.0]), "direction_from_deg"),
        (lambda: WindProfile.from_speed_direction([0.0, 1e3], 1.0, np.nan), "direction_from_deg"),
        (lambda: WindProfile.from_speed_direction([1e3, 0.0], 1.0, 90.0), "altitudes"),
        (lambda: LinearShearWind([1.0, 2.0], [0.0, 0.0, 0.0]), "v_ned_ref"),
        (lambda: LinearShearWind([1.0, 2.0, 0.0], [0.0, 0.0]), "shear_ned_per_m"),
        (lambda: LinearShearWind([1.0, 2.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.0]), "h_ref"),
        (lambda: LinearShearWind([1.0, 2.0, 0.0], [0.0, 0.0, 0.0], np.nan), "h_ref"),
        (lambda: ConstantWind.from_uen([1.0, 2.0]), "v_uen"),
        (lambda: ConstantWind.from_uen([1.0, np.inf, 2.0]), "v_uen"),
        (lambda: WindProfile.from_uen([0.0, 1e3], np.zeros((3, 3))), "v_uen"),
        (lambda: WindProfile.from_uen([0.0, 1e3], np.full((2, 3), np.nan)), "v_uen"),
        (lambda: WindProfile.from_uen([1e3, 0.0], np.zeros((2, 3))), "altitudes"),
        (lambda: LinearShearWind.from_uen([1.0, 2.0], [0.0, 0.0, 0.0]), "v_uen_ref"),
        (lambda: LinearShearWind.from_uen([1.0, 2.0, 0.0], [0.0, np.nan, 0.0]), "shear_uen_per_m"),
    ],
)
def test_bad_input_raises_naming_field(make, field):
    with pytest.raises(ValueError, match=rf"^{field} "):
        make()
