"""Tests of launchjax.gravity against closed forms and a published NASA value."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax  # noqa: F401  (turns on float64)
from launchjax.constants import (
    FT,
    NESC_J2,
    NESC_MU,
    WGS84_A,
    WGS84_MU,
    ZONAL_J2,
    ZONAL_J3,
    ZONAL_J4,
)
from launchjax.gravity import (
    AbstractGravity,
    J2Gravity,
    PointMassGravity,
    UniformGravity,
    ZonalGravity,
    gravity_magnitude,
)

MU, A = WGS84_MU, WGS84_A
# J5, J6 of EGM96-size magnitude, so the degree-6 field is realistic.
J2_TO_J6 = np.array([ZONAL_J2, ZONAL_J3, ZONAL_J4, -2.27e-7, 5.41e-7])


def random_points(n=64, seed=0, r_min=6.3e6, r_max=4.2e7):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u * rng.uniform(r_min, r_max, size=(n, 1))


def rz(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# --- Textbook closed forms (Vallado, Fundamentals of Astrodynamics, sec. 8.7) -------------


def textbook_j2(r, mu=MU, a=A, j2=ZONAL_J2):
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    rn = np.linalg.norm(r, axis=-1)
    k = 1.5 * j2 * (a / rn) ** 2
    s2 = z**2 / rn**2
    fxy = -mu / rn**3 * (1.0 - k * (5.0 * s2 - 1.0))
    fz = -mu / rn**3 * (1.0 - k * (5.0 * s2 - 3.0))
    return np.stack([fxy * x, fxy * y, fz * z], axis=-1)


def textbook_j3_term(r, mu=MU, a=A, j3=ZONAL_J3):
    """J3 perturbing acceleration only."""
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    rn = np.linalg.norm(r, axis=-1)
    c = -5.0 * j3 * mu * a**3 / (2.0 * rn**7)
    gx = c * x * (3.0 * z - 7.0 * z**3 / rn**2)
    gy = c * y * (3.0 * z - 7.0 * z**3 / rn**2)
    gz = c * (6.0 * z**2 - 7.0 * z**4 / rn**2 - 0.6 * rn**2)
    return np.stack([gx, gy, gz], axis=-1)


def textbook_j4_term(r, mu=MU, a=A, j4=ZONAL_J4):
    """J4 perturbing acceleration only."""
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    rn = np.linalg.norm(r, axis=-1)
    c = 15.0 * j4 * mu * a**4 / (8.0 * rn**7)
    s2 = z**2 / rn**2
    gxy = c * (1.0 - 14.0 * s2 + 21.0 * s2**2)
    gz = c * z * (5.0 - 70.0 / 3.0 * s2 + 21.0 * s2**2)
    return np.stack([gxy * x, gxy * y, gz], axis=-1)


def test_j2_textbook_components():
    r = random_points()
    want = textbook_j2(r)
    np.testing.assert_allclose(J2Gravity.wgs84().acceleration(r), want, rtol=1e-13)
    np.testing.assert_allclose(ZonalGravity(MU, A, [ZONAL_J2]).acceleration(r), want, rtol=1e-12)


def test_j3_j4_terms_against_textbook():
    r = random_points(seed=1)
    pm = PointMassGravity(MU).acceleration(r)
    j3_only = ZonalGravity(MU, A, [0.0, ZONAL_J3]).acceleration(r) - pm
    j4_only = ZonalGravity(MU, A, [0.0, 0.0, ZONAL_J4]).acceleration(r) - pm
    scale = np.abs(textbook_j3_term(r)).max()
    np.testing.assert_allclose(j3_only, textbook_j3_term(r), rtol=1e-6, atol=1e-9 * scale)
    scale = np.abs(textbook_j4_term(r)).max()
    np.testing.assert_allclose(j4_only, textbook_j4_term(r), rtol=1e-6, atol=1e-9 * scale)
    # and the full J2-J4 field is the sum of the three
    full = ZonalGravity.wgs84().acceleration(r)
    want = textbook_j2(r) + textbook_j3_term(r) + textbook_j4_term(r)
    np.testing.assert_allclose(full, want, rtol=1e-12)


@pytest.mark.parametrize(
    "model",
    [
        PointMassGravity(),
        J2Gravity.wgs84(),
        ZonalGravity.wgs84(),
        ZonalGravity(MU, A, J2_TO_J6),
        UniformGravity(9.81, [1.0, -2.0, 0.5]),
    ],
    ids=["point", "j2", "zonal4", "zonal6", "uniform"],
)
def test_minus_grad_potential_is_acceleration(model):
    r = jnp.asarray(random_points(seed=2))
    g_ad = jax.vmap(jax.grad(lambda x: -model.potential(x)))(r)
    g = model.acceleration(r)
    err = np.linalg.norm(g_ad - g, axis=-1) / np.linalg.norm(g, axis=-1)
    assert err.max() < 1e-12


def test_point_mass_limit():
    r = random_points(seed=3)
    pm = PointMassGravity(MU)
    want = -MU * r / np.linalg.norm(r, axis=-1, keepdims=True) ** 3
    np.testing.assert_allclose(pm.acceleration(r), want, rtol=1e-14)
    np.testing.assert_allclose(pm.potential(r), -MU / np.linalg.norm(r, axis=-1), rtol=1e-14)
    for model in (
        ZonalGravity(MU, A, np.zeros(5)),
        ZonalGravity(MU, A, np.zeros(0)),
        J2Gravity(MU, A, 0.0),
    ):
        np.testing.assert_allclose(model.acceleration(r), want, rtol=1e-14)
        np.testing.assert_allclose(model.potential(r), pm.potential(r), rtol=1e-14)
    # far away the harmonics fade as J2 (a/r)^2
    far = np.array([[3e9, 1e9, 2e9]])
    rel = np.linalg.norm(ZonalGravity.wgs84().acceleration(far) - pm.acceleration(far))
    rel /= np.linalg.norm(pm.acceleration(far))
    assert rel < 3.0 * ZONAL_J2 * (A / np.linalg.norm(far)) ** 2


def test_axisymmetric_about_z():
    model = ZonalGravity(MU, A, J2_TO_J6)
    r = random_points(seed=4)
    for theta in (0.3, 2.0, -1.1):
        rot = rz(theta)
        g_rot = model.acceleration(r @ rot.T)
        np.testing.assert_allclose(g_rot, model.acceleration(r) @ rot.T, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(model.potential(r @ rot.T), model.potential(r), rtol=1e-13)


def test_even_zonals_symmetric_about_equator():
    model = ZonalGravity(MU, A, [ZONAL_J2, 0.0, ZONAL_J4])
    r = random_points(seed=5)
    flip = np.diag([1.0, 1.0, -1.0])
    np.testing.assert_allclose(
        model.acceleration(r @ flip), model.acceleration(r) @ flip, rtol=1e-13
    )


def test_nesc_gravity_at_30000_ft():
    # NASA/TM-2015-218675 (NESC 6-DOF check cases): local gravitational acceleration
    # 32.1065 ft/s^2 at 30,000 ft geodetic altitude on the equator (lat = lon = 0), with
    # mu = 1.407644311e16 ft^3/s^2, J2 = 1.08262982e-3 (gravitational only, no centrifugal).
    r = jnp.array([WGS84_A + 30000.0 * FT, 0.0, 0.0])
    for model in (J2Gravity.nesc(), ZonalGravity.nesc()):
        g_ft = float(gravity_magnitude(model, r)) / FT
        assert abs(g_ft - 32.1065) < 5e-5
        assert model.mu == NESC_MU


def test_preset_constants():
    z = ZonalGravity.wgs84()
    assert z.mu == WGS84_MU and z.radius == WGS84_A and z.degree == 4
    np.testing.assert_array_equal(z.j, [ZONAL_J2, ZONAL_J3, ZONAL_J4])
    n = ZonalGravity.nesc()
    np.testing.assert_array_equal(n.j, [NESC_J2])
    assert J2Gravity.nesc().j2 == NESC_J2 and J2Gravity.wgs84().j2 == ZONAL_J2
    assert all(isinstance(m, AbstractGravity) for m in (z, n, PointMassGravity(), UniformGravity()))


def test_shapes_jit_vmap_grad():
    model = ZonalGravity(MU, A, J2_TO_J6)
    r = jnp.asarray(random_points(n=20, seed=6)).reshape(4, 5, 3)
    g = model.acceleration(r)
    assert g.shape == (4, 5, 3) and g.dtype == jnp.float64
    assert model.potential(r).shape == (4, 5)
    jitted = jax.jit(lambda m, x: m.acceleration(x))
    np.testing.assert_allclose(jitted(model, r), g, rtol=1e-15)
    np.testing.assert_allclose(jax.vmap(model.acceleration)(r.reshape(20, 3)), g.reshape(20, 3))
    # gravity gradient tensor is symmetric (g is a gradient field)
    jac = jax.jacfwd(model.acceleration)(r[0, 0])
    np.testing.assert_allclose(jac, jac.T, rtol=1e-10, atol=1e-20)
    assert abs(np.trace(jac)) < 1e-10 * np.abs(jac).max()  # Laplace: div g = 0


def test_dispersed_parameters_vmap_and_grad():
    r = jnp.array([4e6, 3e6, 4.5e6])
    mus = jnp.linspace(0.99, 1.01, 7) * MU
    g = jax.vmap(lambda mu: J2Gravity(mu, A, ZONAL_J2).acceleration(r))(mus)
    np.testing.assert_allclose(g, (mus / MU)[:, None] * J2Gravity.wgs84().acceleration(r))
    # d g / d J2 from the textbook: linear in J2
    dgdj2 = jax.jacfwd(lambda j2: J2Gravity(MU, A, j2).acceleration(r))(ZONAL_J2)
    want = (textbook_j2(np.asarray(r)) - textbook_j2(np.asarray(r), j2=0.0)) / ZONAL_J2
    np.testing.assert_allclose(dgdj2, want, rtol=1e-9)
    dgdj = jax.jacfwd(lambda j: ZonalGravity(MU, A, j).acceleration(r))(jnp.asarray(J2_TO_J6))
    assert dgdj.shape == (3, 5) and np.all(np.isfinite(dgdj))


@pytest.mark.parametrize(
    "model", [PointMassGravity(), J2Gravity.wgs84(), ZonalGravity(MU, A, J2_TO_J6)]
)
def test_no_nan_at_poles_or_centre(model):
    for z in (6356752.0, -6356752.0, 1.0e7):
        r = jnp.array([0.0, 0.0, z])
        g = model.acceleration(r)
        assert np.all(np.isfinite(g)) and g[0] == 0.0 and g[1] == 0.0
        assert -np.sign(z) * g[2] > 9.0 * (6356752.0 / abs(z)) ** 2
        assert np.all(np.isfinite(jax.jacfwd(model.acceleration)(r)))
        assert np.all(np.isfinite(jax.grad(model.potential)(r)))
    origin = jnp.zeros(3)
    np.testing.assert_array_equal(model.acceleration(origin), 0.0)
    assert np.all(np.isfinite(jax.jacfwd(model.acceleration)(origin)))
    assert np.all(np.isfinite(jax.grad(model.potential)(origin)))


def test_pole_value_matches_textbook():
    model = J2Gravity.wgs84()
    r = np.array([0.0, 0.0, 6356752.314])
    np.testing.assert_allclose(model.acceleration(r), textbook_j2(r), rtol=1e-14)
    np.testing.assert_allclose(
        ZonalGravity(MU, A, [ZONAL_J2]).acceleration(r), textbook_j2(r), rtol=1e-13
    )


def test_uniform_gravity():
    ug = UniformGravity()
    r = random_points(n=6, seed=7).reshape(2, 3, 3)
    np.testing.assert_array_equal(
        ug.acceleration(r), np.broadcast_to([0.0, 0.0, -9.80665], r.shape)
    )
    np.testing.assert_allclose(ug.potential(r), 9.80665 * r[..., 2])
    tilted = UniformGravity(2.0, [3.0, 0.0, -4.0])
    np.testing.assert_allclose(tilted.acceleration(np.zeros(3)), [1.2, 0.0, -1.6])
    np.testing.assert_allclose(np.linalg.norm(tilted.direction), 1.0)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: PointMassGravity(-1.0), "mu"),
        (lambda: PointMassGravity(np.nan), "mu"),
        (lambda: J2Gravity(MU, 0.0, ZONAL_J2), "radius"),
        (lambda: J2Gravity(MU, A, np.inf), "j2"),
        (lambda: ZonalGravity(0.0, A, [ZONAL_J2]), "mu"),
        (lambda: ZonalGravity(MU, -A, [ZONAL_J2]), "radius"),
        (lambda: ZonalGravity(MU, A, [ZONAL_J2, np.nan]), "j"),
        (lambda: ZonalGravity(MU, A, [[ZONAL_J2]]), "j"),
        (lambda: ZonalGravity(MU, A, ZONAL_J2), "j"),
        (lambda: ZonalGravity([MU, MU], A, [ZONAL_J2]), "mu"),
        (lambda: UniformGravity(-9.8), "g"),
        (lambda: UniformGravity(9.8, [0.0, 0.0]), "direction"),
        (lambda: UniformGravity(9.8, [0.0, 0.0, 0.0]), "direction"),
    ],
)
def test_bad_input_raises_naming_field(make, field):
    with pytest.raises(ValueError, match=rf"^{field} "):
        make()


def test_constructors_trace_under_jit():
    @jax.jit
    def f(mu, j):
        return ZonalGravity(mu, A, j).acceleration(jnp.array([A, 0.0, 0.0]))

    np.testing.assert_allclose(
        f(MU, jnp.asarray([ZONAL_J2])), J2Gravity.wgs84().acceleration([A, 0.0, 0.0])
    )
