"""Tests of launchjax.frames: ellipsoid, geodetic <-> ECEF, ECI <-> ECEF, local-level DCMs.

External reference: PROJ via pyproj (EPSG:4979 WGS 84 geographic 3D -> EPSG:4978 WGS 84
geocentric, and a "+proj=cart +R=..." pipeline for a sphere). PROJ's cart inverse is a single
Bowring step (its error grows with height: 2.5e-9 rad and 2.5 cm at 2000 km), so PROJ's
forward transform is the reference at altitude and its inverse only near the surface.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pyproj
import pytest

import launchjax  # noqa: F401  (turns on float64)
from launchjax import frames as F
from launchjax.constants import WGS84_A, WGS84_B, WGS84_E2, WGS84_F, WGS84_OMEGA

SPHERE = F.Ellipsoid.sphere(6371000.0)
LAT = np.deg2rad(np.concatenate([np.linspace(-90.0, 90.0, 91), [-89.9999, 1e-9, 89.9999]]))
LON = np.deg2rad(np.linspace(-180.0, 180.0, 37))
H = np.array([-10e3, -1.0, 0.0, 1.0, 1e3, 1e4, 1e5, 4e5, 1e6, 2e6])
LAT_TOL = 1e-11  # rad
H_TOL = 1e-6  # m


def _grid():
    return np.meshgrid(LAT, LON, H, indexing="ij")


# --- Ellipsoid ----------------------------------------------------------------------------


def test_wgs84_and_derived_properties():
    assert float(F.WGS84.a) == WGS84_A and float(F.WGS84.f) == WGS84_F
    assert np.isclose(F.WGS84.b, WGS84_B, rtol=1e-15)
    assert np.isclose(F.WGS84.e2, WGS84_E2, rtol=1e-15)
    assert np.isclose(F.WGS84.ep2, WGS84_E2 / (1 - WGS84_E2), rtol=1e-15)
    assert float(SPHERE.f) == 0.0 and float(SPHERE.e2) == 0.0 and float(SPHERE.b) == 6371000.0
    assert len(jax.tree_util.tree_leaves(F.WGS84)) == 2
    assert F.WGS84.a.dtype == jnp.float64


def test_ellipsoid_parameters_are_differentiable_leaves():
    # d x / d a at (0, 0, 0) is 1; d z / d f at the pole is -a (b = a (1 - f)).
    dx_da = jax.grad(lambda a: F.geodetic_to_ecef(0.0, 0.0, 0.0, F.Ellipsoid(a, WGS84_F))[0])
    assert np.isclose(dx_da(WGS84_A), 1.0, rtol=1e-14)
    dz_df = jax.grad(lambda f: F.geodetic_to_ecef(np.pi / 2, 0.0, 0.0, F.Ellipsoid(WGS84_A, f))[2])
    assert np.isclose(dz_df(WGS84_F), -WGS84_A, rtol=1e-12)
    # vmap over a batch of ellipsoids.
    ells = jax.vmap(lambda a: F.Ellipsoid(a, 0.0))(jnp.array([1.0, 2.0]))
    r = jax.vmap(lambda e: F.geodetic_to_ecef(0.0, 0.0, 0.0, e))(ells)
    np.testing.assert_allclose(r[:, 0], [1.0, 2.0])


@pytest.mark.parametrize(
    "a, f, name",
    [
        (-1.0, 0.0, "a"),
        (0.0, 0.0, "a"),
        (np.nan, 0.0, "a"),
        (1.0, 1.0, "f"),
        (1.0, 1.5, "f"),
        (1.0, -0.1, "f"),
        (1.0, np.inf, "f"),
    ],
)
def test_ellipsoid_rejects_bad_parameters(a, f, name):
    with pytest.raises(ValueError, match=rf"^{name} "):
        F.Ellipsoid(a, f)


def test_bad_shapes_raise_naming_the_argument():
    with pytest.raises(ValueError, match="r_e"):
        F.ecef_to_geodetic(jnp.zeros(2))
    with pytest.raises(ValueError, match="r_e"):
        F.ecef_to_geodetic(jnp.zeros((3, 4)))
    with pytest.raises(ValueError, match="r_e"):
        F.geocentric_latitude(jnp.zeros(4))
    with pytest.raises(ValueError, match="r_i"):
        F.eci_to_ecef(jnp.zeros(2), 0.0)
    with pytest.raises(ValueError, match="v_e"):
        F.ecef_to_eci_velocity(jnp.zeros(3), jnp.zeros(4), 0.0)


# --- Geodetic <-> ECEF --------------------------------------------------------------------


@pytest.mark.parametrize("ellipsoid", [F.WGS84, SPHERE, F.Ellipsoid(6378137.0, 1 / 150.0)])
def test_geodetic_round_trip_global_grid(ellipsoid):
    lat, lon, h = _grid()
    r = F.geodetic_to_ecef(lat, lon, h, ellipsoid)
    assert r.shape == lat.shape + (3,)
    lat2, lon2, h2 = jax.jit(F.ecef_to_geodetic)(r, ellipsoid)
    assert np.max(np.abs(lat2 - lat)) < LAT_TOL
    assert np.max(np.abs(h2 - h)) < H_TOL
    dlon = np.angle(np.exp(1j * (np.asarray(lon2) - lon)))
    off_pole = np.abs(lat) < np.deg2rad(89.0)
    assert np.max(np.abs(dlon[off_pole])) < 1e-13


def test_geodetic_exact_poles_and_equator():
    b = float(F.WGS84.b)
    for sign in (1.0, -1.0):
        lat, lon, h = F.ecef_to_geodetic(jnp.array([0.0, 0.0, sign * (b + 1234.5)]))
        assert float(lat) == sign * np.pi / 2 and float(lon) == 0.0
        assert abs(float(h) - 1234.5) < 1e-8
    lat, lon, h = F.ecef_to_geodetic(jnp.array([0.0, -(WGS84_A + 10.0), 0.0]))
    assert float(lat) == 0.0 and np.isclose(lon, -np.pi / 2) and abs(float(h) - 10.0) < 1e-8


def test_geodetic_against_pyproj_wgs84():
    lat, lon, h = _grid()
    fwd = pyproj.Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
    x, y, z = fwd.transform(np.rad2deg(lon), np.rad2deg(lat), h)
    r_ref = np.stack([x, y, z], axis=-1)
    r = np.asarray(F.geodetic_to_ecef(lat, lon, h))
    assert np.max(np.abs(r - r_ref)) < 1e-8
    lat2, _, h2 = F.ecef_to_geodetic(r_ref)
    assert np.max(np.abs(lat2 - lat)) < LAT_TOL
    assert np.max(np.abs(h2 - h)) < H_TOL
    # PROJ's inverse, near the surface only (see module docstring).
    inv = pyproj.Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)
    near = (h >= 0) & (h <= 1e3)
    _, lat_p, h_p = inv.transform(x[near], y[near], z[near])
    assert np.max(np.abs(np.deg2rad(lat_p) - np.asarray(lat2)[near])) < 1e-13
    assert np.max(np.abs(h_p - np.asarray(h2)[near])) < 1e-7


def test_geodetic_sphere_against_pyproj_and_closed_form():
    radius = 6371000.0
    lat, lon, h = _grid()
    cart = pyproj.Transformer.from_pipeline(
        f"+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        f"+step +proj=cart +R={radius}"
    )
    x, y, z = cart.transform(np.rad2deg(lon), np.rad2deg(lat), h)
    r_ref = np.stack([x, y, z], axis=-1)
    assert np.max(np.abs(np.asarray(F.geodetic_to_ecef(lat, lon, h, SPHERE)) - r_ref)) < 1e-8
    lat2, _, h2 = F.ecef_to_geodetic(r_ref, SPHERE)
    np.testing.assert_allclose(h2, np.linalg.norm(r_ref, axis=-1) - radius, atol=1e-8)
    np.testing.assert_allclose(lat2, F.geocentric_latitude(r_ref), atol=1e-15)
    assert np.max(np.abs(lat2 - lat)) < LAT_TOL


def test_geocentric_latitude():
    lat = np.deg2rad(np.linspace(-89.0, 89.0, 31))
    r = F.geodetic_to_ecef(lat, 0.3, 0.0)
    expected = np.arctan((1 - WGS84_E2) * np.tan(lat))  # on the surface
    np.testing.assert_allclose(F.geocentric_latitude(r), expected, atol=1e-15)
    assert float(F.geocentric_latitude(jnp.zeros(3))) == 0.0


def test_geodetic_gradients_match_inverse_jacobian():
    x0 = jnp.array([0.7, -2.1, 350e3])
    j_fwd = jax.jacfwd(lambda x: F.geodetic_to_ecef(x[0], x[1], x[2]))(x0)
    r0 = F.geodetic_to_ecef(*x0)
    j_inv = jax.jacrev(lambda r: jnp.stack(F.ecef_to_geodetic(r)))(r0)
    # Compare with the rounding scale of the product (h and lat differ by ~6e6 in units).
    bound = 1e-12 * (np.abs(j_inv) @ np.abs(j_fwd))
    assert np.all(np.abs(j_inv @ j_fwd - np.eye(3)) <= bound)


@pytest.mark.parametrize("ellipsoid", [F.WGS84, SPHERE])
def test_no_nan_values_or_gradients_at_special_points(ellipsoid):
    b, a = float(ellipsoid.b), float(ellipsoid.a)
    points = jnp.array(
        [
            [0.0, 0.0, b],
            [0.0, 0.0, -b],
            [0.0, 0.0, b + 2e6],
            [a, 0.0, 0.0],
            [0.0, a, 0.0],
            [-a, 0.0, 0.0],
            [a - 10e3, 0.0, 0.0],
            [1e-30, 0.0, b],
            [0.0, 0.0, 0.0],
        ]
    )

    def total(r):
        lat, lon, h = F.ecef_to_geodetic(r, ellipsoid)
        return lat + lon + 1e-6 * h + F.geocentric_latitude(r)

    values = jax.jit(jax.vmap(total))(points)
    grads = jax.jit(jax.vmap(jax.grad(total)))(points)
    jac = jax.vmap(jax.jacfwd(lambda r: jnp.stack(F.ecef_to_geodetic(r, ellipsoid))))(points)
    assert np.all(np.isfinite(values)) and np.all(np.isfinite(grads)) and np.all(np.isfinite(jac))
    # At the north pole d h / d z = 1; on the equator at lon 0, d lon / d y = 1 / a.
    np.testing.assert_allclose(jac[0, 2], [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(jac[3, 1], [0.0, 1.0 / a, 0.0], atol=1e-20)

    fwd = jax.grad(lambda x: jnp.sum(F.geodetic_to_ecef(x[0], x[1], x[2], ellipsoid)))
    for x in ([np.pi / 2, 0.0, 0.0], [-np.pi / 2, 1.0, 0.0], [0.0, 0.0, 0.0]):
        assert np.all(np.isfinite(fwd(jnp.array(x))))


# --- ECI <-> ECEF -------------------------------------------------------------------------


def test_earth_rotation_angle():
    assert np.isclose(F.earth_rotation_angle(2 * np.pi / WGS84_OMEGA), 2 * np.pi, rtol=1e-15)
    assert float(F.earth_rotation_angle(10.0, omega=0.1, angle0=1.0)) == 2.0
    assert np.isclose(2 * np.pi / WGS84_OMEGA, 86164.09, atol=0.01)  # sidereal day


def test_eci_ecef_at_known_angles():
    np.testing.assert_allclose(F.dcm_ei(0.0), np.eye(3), atol=0)
    # After a quarter turn the ECI x axis lies over longitude -90 deg.
    np.testing.assert_allclose(
        F.eci_to_ecef(jnp.array([1.0, 0.0, 0.0]), np.pi / 2), [0.0, -1.0, 0.0], atol=1e-16
    )
    np.testing.assert_allclose(
        F.ecef_to_eci(jnp.array([1.0, 0.0, 0.0]), np.pi / 2), [0.0, 1.0, 0.0], atol=1e-16
    )
    ang = 0.3
    c, s = np.cos(ang), np.sin(ang)
    np.testing.assert_allclose(F.dcm_ei(ang), [[c, s, 0], [-s, c, 0], [0, 0, 1]], atol=1e-16)
    np.testing.assert_allclose(F.dcm_ie(ang), np.asarray(F.dcm_ei(ang)).T, atol=0)


def test_eci_ecef_round_trip_and_broadcasting():
    rng = np.random.default_rng(1)
    r_i = rng.normal(size=(5, 7, 3)) * 7e6
    v_i = rng.normal(size=(5, 7, 3)) * 7e3
    angle = rng.uniform(-10, 10, size=(7,))
    r_e = F.eci_to_ecef(r_i, angle)
    assert r_e.shape == (5, 7, 3)
    np.testing.assert_allclose(F.ecef_to_eci(r_e, angle), r_i, rtol=0, atol=1e-8)
    np.testing.assert_allclose(np.linalg.norm(r_e, axis=-1), np.linalg.norm(r_i, axis=-1))
    v_e = F.eci_to_ecef_velocity(r_i, v_i, angle)
    np.testing.assert_allclose(F.ecef_to_eci_velocity(r_e, v_e, angle), v_i, atol=1e-10)
    # vmap gives the same as broadcasting.
    vm = jax.vmap(jax.vmap(F.eci_to_ecef, in_axes=(0, 0)), in_axes=(0, None))(r_i, angle)
    np.testing.assert_allclose(vm, r_e, atol=0)


def test_velocity_transform_is_the_time_derivative():
    # r_e(t) = C_ei(w t) r_i(t) for a straight-line inertial motion; d r_e / dt by autodiff.
    omega = 7.292115e-5
    r0, v0 = jnp.array([6.5e6, 1.0e6, 2.0e6]), jnp.array([100.0, 7500.0, -300.0])
    t = 123.0
    drdt = jax.jacfwd(lambda s: F.eci_to_ecef(r0 + v0 * s, F.earth_rotation_angle(s, omega)))(t)
    v_e = F.eci_to_ecef_velocity(r0 + v0 * t, v0, F.earth_rotation_angle(t, omega), omega)
    np.testing.assert_allclose(v_e, drdt, rtol=1e-13, atol=1e-10)
    # A point fixed on the Earth has v_i = w x r_i and zero ECEF velocity.
    r_e = F.geodetic_to_ecef(0.5, 1.0, 0.0)
    v_i = F.ecef_to_eci_velocity(r_e, jnp.zeros(3), 0.7, omega)
    r_i = F.ecef_to_eci(r_e, 0.7)
    np.testing.assert_allclose(v_i, np.cross([0, 0, omega], r_i), atol=1e-12)
    np.testing.assert_allclose(F.eci_to_ecef_velocity(r_i, v_i, 0.7, omega), 0.0, atol=1e-12)


# --- Local-level frames -------------------------------------------------------------------


def test_local_dcms_orthonormal_and_related():
    lat, lon = np.meshgrid(LAT, LON, indexing="ij")
    c_ge, c_ne = F.dcm_ge(lat, lon), F.dcm_ne(lat, lon)
    assert c_ge.shape == lat.shape + (3, 3)
    eye = np.broadcast_to(np.eye(3), c_ge.shape)
    for c in (c_ge, c_ne):
        np.testing.assert_allclose(c @ np.swapaxes(c, -1, -2), eye, atol=1e-15)
        np.testing.assert_allclose(np.linalg.det(c), 1.0, atol=1e-15)
    c_ng = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # UEN -> NED
    np.testing.assert_allclose(c_ne, c_ng @ c_ge, atol=1e-16)
    np.testing.assert_allclose(F.dcm_eg(lat, lon), np.swapaxes(c_ge, -1, -2), atol=0)
    np.testing.assert_allclose(F.dcm_en(lat, lon), np.swapaxes(c_ne, -1, -2), atol=0)


def test_uen_axes_on_the_equator_and_at_the_pole():
    np.testing.assert_allclose(F.dcm_eg(0.0, 0.0), np.eye(3), atol=0)  # Up=+x, East=+y, North=+z
    c_eg = F.dcm_eg(np.pi / 2, 0.0)
    np.testing.assert_allclose(c_eg[:, 0], [0, 0, 1], atol=1e-16)  # Up = +z at the north pole
    c_en = F.dcm_en(0.0, np.pi / 2)
    np.testing.assert_allclose(c_en, [[0, -1, 0], [0, 0, -1], [1, 0, 0]], atol=1e-16)


def test_uen_axes_are_the_geodetic_directions():
    # Up = d r / d h, East ~ d r / d lon, North ~ d r / d lat (geodetic, not geocentric).
    lat, lon, h = 0.6, -1.9, 5e3
    jac = jax.jacfwd(lambda x: F.geodetic_to_ecef(x[0], x[1], x[2]))(jnp.array([lat, lon, h]))
    c_eg = np.asarray(F.dcm_eg(lat, lon))
    np.testing.assert_allclose(c_eg[:, 0], jac[:, 2], atol=1e-15)
    np.testing.assert_allclose(c_eg[:, 1], jac[:, 1] / np.linalg.norm(jac[:, 1]), atol=1e-15)
    np.testing.assert_allclose(c_eg[:, 2], jac[:, 0] / np.linalg.norm(jac[:, 0]), atol=1e-15)


def test_jit_vmap_grad_of_local_dcms():
    lat, lon = jnp.array([np.pi / 2, 0.0, -np.pi / 2]), jnp.array([0.0, 0.0, 2.0])
    jitted = jax.jit(F.dcm_ne)(lat, lon)
    np.testing.assert_allclose(jitted, jax.vmap(F.dcm_ne)(lat, lon), atol=0)
    g = jax.vmap(jax.grad(lambda a, b: jnp.sum(F.dcm_ge(a, b) ** 3), argnums=(0, 1)))(lat, lon)
    assert all(np.all(np.isfinite(x)) for x in g)


@pytest.mark.parametrize("ellipsoid", [F.WGS84, SPHERE])
def test_geodetic_ned_is_dcm_ne_at_the_geodetic_point(ellipsoid):
    # The trigonometry-free C_ne of ecef_to_geodetic_ned equals dcm_ne(lat, lon) over the
    # global grid, poles and heights included, and its lat, lon, h are ecef_to_geodetic's.
    lat, lon, h = (x.ravel() for x in _grid())
    r_e = F.geodetic_to_ecef(lat, lon, h, ellipsoid)
    lat_g, lon_g, h_g, c_ne = F.ecef_to_geodetic_ned(r_e, ellipsoid)
    for got, want in zip((lat_g, lon_g, h_g), F.ecef_to_geodetic(r_e, ellipsoid)):
        np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(c_ne, F.dcm_ne(lat_g, lon_g), rtol=0, atol=2e-15)
    # On the polar axis the longitude is 0: North is -x, East +y (north pole).
    _, lon_p, _, c_p = F.ecef_to_geodetic_ned(jnp.array([0.0, 0.0, float(ellipsoid.b)]), ellipsoid)
    assert float(lon_p) == 0.0
    np.testing.assert_allclose(c_p, F.dcm_ne(np.pi / 2, 0.0), atol=1e-16)


def test_geodetic_ned_gradients_finite_on_the_axis_and_equal_elsewhere():
    def c_ne_sum(r, fn):
        return jnp.sum(fn(r) * jnp.arange(1.0, 10.0).reshape(3, 3))

    via_angles = lambda r: F.dcm_ne(*F.ecef_to_geodetic(r)[:2])  # noqa: E731
    direct = lambda r: F.ecef_to_geodetic_ned(r)[3]  # noqa: E731
    r = jnp.array([3.1e6, -4.2e6, 3.3e6])
    np.testing.assert_allclose(
        jax.grad(c_ne_sum)(r, direct), jax.grad(c_ne_sum)(r, via_angles), rtol=1e-9, atol=1e-22
    )
    for axis in ([0.0, 0.0, float(F.WGS84.b)], [0.0, 0.0, 0.0]):
        assert np.all(np.isfinite(jax.grad(c_ne_sum)(jnp.array(axis), direct)))


def test_up_east_north_and_ned_components():
    """v_g = C_gn v_n at one point: C_ge (seed eq. 2) against C_ne, and the two conversions."""
    lat, lon = np.deg2rad(-41.3), np.deg2rad(174.8)
    c_gn = np.asarray(F.dcm_ge(lat, lon)) @ np.asarray(F.dcm_en(lat, lon))
    np.testing.assert_allclose(c_gn, F.DCM_GN, atol=1e-15)
    v = np.random.default_rng(3).normal(size=(5, 3))
    np.testing.assert_allclose(F.uen_from_ned(v), v @ F.DCM_GN.T, rtol=1e-15)
    np.testing.assert_array_equal(F.ned_from_uen(F.uen_from_ned(v)), v)
