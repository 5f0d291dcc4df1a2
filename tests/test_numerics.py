"""Tests of launchjax.numerics: safe functions, interpolation, smooth limits, input checks.

References are closed forms and independent implementations: numpy (np.interp, np.hypot,
np.arctan2) and scipy.interpolate.RegularGridInterpolator.
"""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

import launchjax  # noqa: F401  (turns on float64)
from launchjax import numerics as N

RNG = np.random.default_rng(20240601)

# Jitted entry points: one compilation per shape instead of one per primitive (eager mode),
# which keeps the file fast; `test_interp1d_vmap_and_eager_match_jit` checks the eager path agrees.
interp1d = jax.jit(N.interp1d, static_argnames="smoothing")
interp_table = jax.jit(N.interp_table)
smooth_max = jax.jit(N.smooth_max, static_argnames=("sharpness", "axis"))


# --- safe_* ----------------------------------------------------------------------------------


def test_safe_sqrt_values_and_zero_gradient_at_zero():
    x = np.array([0.0, 1e-300, 1e-12, 0.25, 2.0, 1e12])
    np.testing.assert_allclose(N.safe_sqrt(x), np.sqrt(x), rtol=1e-15, atol=0)
    assert float(N.safe_sqrt(0.0)) == 0.0
    assert float(jax.grad(N.safe_sqrt)(0.0)) == 0.0
    # Away from 0 the gradient is 1 / (2 sqrt(x)).
    np.testing.assert_allclose(jax.grad(N.safe_sqrt)(4.0), 0.25, rtol=1e-15)


def test_safe_norm_values_axis_keepdims():
    x = RNG.normal(size=(5, 3))
    np.testing.assert_allclose(N.safe_norm(x), np.linalg.norm(x, axis=-1), rtol=1e-15)
    np.testing.assert_allclose(N.safe_norm(x, axis=0), np.linalg.norm(x, axis=0), rtol=1e-15)
    assert N.safe_norm(x, keepdims=True).shape == (5, 1)
    np.testing.assert_allclose(N.safe_norm([3.0, 4.0]), 5.0, rtol=1e-15)


def test_safe_norm_zero_vector_value_and_gradient():
    assert float(N.safe_norm(jnp.zeros(3))) == 0.0
    g = jax.jit(jax.grad(N.safe_norm))(jnp.zeros(3))
    assert np.all(np.isfinite(g)) and np.all(g == 0.0)
    # Away from 0 the gradient is x / |x|.
    x = jnp.array([1.0, -2.0, 2.0])
    np.testing.assert_allclose(jax.jit(jax.grad(N.safe_norm))(x), x / 3.0, rtol=1e-15)


def test_safe_normalize_values_and_zero_vector():
    x = RNG.normal(size=(4, 3))
    np.testing.assert_allclose(
        N.safe_normalize(x), x / np.linalg.norm(x, axis=-1, keepdims=True), rtol=1e-15
    )
    np.testing.assert_array_equal(N.safe_normalize(jnp.zeros(3)), np.zeros(3))
    jac = jax.jit(jax.jacobian(N.safe_normalize))(jnp.zeros(3))
    assert np.all(np.isfinite(jac)) and np.all(jac == 0.0)
    # Jacobian of x/|x| is (I - n n^T)/|x|.
    x = jnp.array([0.0, 3.0, 4.0])
    n = np.asarray(x) / 5.0
    np.testing.assert_allclose(
        jax.jit(jax.jacobian(N.safe_normalize))(x), (np.eye(3) - np.outer(n, n)) / 5.0, atol=1e-15
    )


def test_safe_atan2_values_all_quadrants_and_origin():
    y = np.array([0.0, 1.0, 1.0, -1.0, -1.0, 0.0, 0.0, 1.0, -1.0, 1e-300])
    x = np.array([1.0, 1.0, -1.0, -1.0, 1.0, -1.0, 0.0, 0.0, 0.0, 0.0])
    expected = np.arctan2(y, x)
    expected[6] = 0.0  # the origin maps to 0
    np.testing.assert_allclose(N.safe_atan2(y, x), expected, rtol=1e-15, atol=0)


def test_safe_atan2_finite_zero_gradient_at_origin():
    gy, gx = jax.grad(N.safe_atan2, argnums=(0, 1))(0.0, 0.0)
    assert float(gy) == 0.0 and float(gx) == 0.0
    # Elsewhere d/dy = x / r^2, d/dx = -y / r^2.
    gy, gx = jax.grad(N.safe_atan2, argnums=(0, 1))(1.0, 2.0)
    np.testing.assert_allclose([gy, gx], [2.0 / 5.0, -1.0 / 5.0], rtol=1e-15)


# --- searchsorted ----------------------------------------------------------------------------


@pytest.mark.parametrize("n", [2, 9, N.COMPARE_ALL_MAX, N.COMPARE_ALL_MAX + 1, 867, 5000])
@pytest.mark.parametrize("side", ["left", "right"])
def test_searchsorted_matches_numpy_both_methods(n, side):
    """Both methods (comparison with every knot up to COMPARE_ALL_MAX knots, two levels
    above) give numpy's indices, at the knots themselves, between them, outside, at +-inf
    and NaN, also for repeated knots."""
    knots = np.sort(RNG.uniform(-10.0, 10.0, n))
    knots[n // 3 : n // 3 + 2] = knots[n // 3]  # a repeated knot (a step in a table)
    x = np.concatenate([knots, RNG.uniform(-12.0, 12.0, 64), [-np.inf, np.inf, np.nan]])
    got = jax.jit(N.searchsorted, static_argnames="side")(knots, x, side=side)
    np.testing.assert_array_equal(np.asarray(got), np.searchsorted(knots, x, side=side))


@pytest.mark.parametrize("n", [12, 867])
def test_searchsorted_is_a_loop_free_program(n):
    """The reason for the helper: jnp.searchsorted's default binary search compiles to a
    `while` loop (kernel launches per iteration on XLA's CPU runtime); the helper's lookup,
    of a small table or a large one, compiles to none."""
    knots, x = jnp.linspace(0.0, 1.0, n), jnp.asarray(0.3)
    ours = jax.jit(N.searchsorted).lower(knots, x).compile().as_text()
    default = jax.jit(jnp.searchsorted).lower(knots, x).compile().as_text()
    assert " while(" in default
    assert " while(" not in ours


# --- interp1d --------------------------------------------------------------------------------

XP = np.array([0.0, 0.5, 2.0, 3.0, 5.0])
FP = np.array([1.0, -1.0, 2.0, 2.5, 0.0])


@functools.partial(jax.jit, static_argnames="s")
def _d_interp(x, s):
    return jax.grad(lambda v: N.interp1d(v, XP, FP, smoothing=s))(x)


def test_solve3_against_lapack_for_inertia_like_and_general_matrices():
    rng = np.random.default_rng(3)
    for _ in range(20):
        m = rng.normal(size=(3, 3))
        spd = m @ m.T + np.diag(10.0 ** rng.uniform(3, 8, size=3))  # like an inertia [kg m^2]
        for a in (spd, m):
            b = rng.normal(size=3)
            x = np.asarray(N.solve3(a, b))
            np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-10, atol=1e-14)


def test_solve3_gradient_is_the_inverse_transpose_product():
    rng = np.random.default_rng(4)
    a = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    b, w = rng.normal(size=3), rng.normal(size=3)
    ga, gb = jax.grad(lambda a, b: jnp.dot(w, N.solve3(a, b)), argnums=(0, 1))(a, b)
    lam = np.linalg.solve(a.T, w)  # d(w.x)/db = a^-T w, d/da = -lam x^T
    np.testing.assert_allclose(gb, lam, rtol=1e-10)
    np.testing.assert_allclose(ga, -np.outer(lam, np.linalg.solve(a, b)), rtol=1e-10)


def test_interp1d_exact_on_knots():
    np.testing.assert_array_equal(interp1d(XP, XP, FP), FP)


def test_interp1d_linear_between_knots_and_against_np_interp():
    # Midpoints by hand.
    mids = 0.5 * (XP[1:] + XP[:-1])
    np.testing.assert_allclose(interp1d(mids, XP, FP), 0.5 * (FP[1:] + FP[:-1]), rtol=1e-15)
    x = RNG.uniform(-2.0, 7.0, size=200)
    np.testing.assert_allclose(interp1d(x, XP, FP), np.interp(x, XP, FP), rtol=1e-14, atol=1e-15)


def test_interp1d_clamped_outside():
    np.testing.assert_array_equal(interp1d([-10.0, -1e-3], XP, FP), [FP[0], FP[0]])
    np.testing.assert_array_equal(interp1d([5.0 + 1e-9, 1e6], XP, FP), [FP[-1], FP[-1]])
    # Slope zero outside the table.
    assert float(_d_interp(-1.0, 0.0)) == 0.0
    assert float(_d_interp(9.0, 0.0)) == 0.0


def test_interp1d_shapes_and_vector_valued_table():
    fp2 = np.stack([FP, 2.0 * FP + 1.0, -FP], axis=1)  # (n, 3)
    x = RNG.uniform(-1.0, 6.0, size=(4, 6))
    y = interp1d(x, XP, fp2)
    assert y.shape == (4, 6, 3)
    for k in range(3):
        np.testing.assert_allclose(y[..., k], np.interp(x, XP, fp2[:, k]), rtol=1e-14, atol=1e-14)
    assert interp1d(1.0, XP, FP).shape == ()
    assert interp1d(1.0, XP, fp2).shape == (3,)


def test_interp1d_smoothing_equals_linear_outside_blend_zone():
    s = 0.2  # below half the smallest knot spacing (0.5)
    half = 0.5 * s
    x = RNG.uniform(-1.0, 6.0, size=500)
    d = np.min(np.abs(x[:, None] - XP[1:-1][None, :]), axis=1)
    far = x[d >= half]
    np.testing.assert_allclose(
        interp1d(far, XP, FP, smoothing=s), np.interp(far, XP, FP), rtol=1e-13, atol=1e-14
    )
    # The end knots are not smoothed (no kink to blend inside the table).
    np.testing.assert_allclose(interp1d(XP[[0, -1]], XP, FP, smoothing=s), FP[[0, -1]])


def test_interp1d_smoothing_is_c1_across_knots():
    s = 0.2
    half = 0.5 * s
    slopes = np.diff(FP) / np.diff(XP)
    for k, knot in enumerate(XP[1:-1]):
        left, right = slopes[k], slopes[k + 1]
        eps = 1e-9
        d_minus = float(_d_interp(knot - eps, s))
        d_plus = float(_d_interp(knot + eps, s))
        d_at = float(_d_interp(knot, s))
        mean = 0.5 * (left + right)
        # Derivative continuous at the knot: the mean of the adjacent slopes.
        np.testing.assert_allclose([d_minus, d_at, d_plus], mean, atol=1e-7)
        # ...and at the zone edges it joins the linear slopes continuously.
        np.testing.assert_allclose(_d_interp(knot - half - 1e-9, s), left, rtol=1e-12)
        np.testing.assert_allclose(_d_interp(knot - half + 1e-9, s), left, atol=1e-6)
        np.testing.assert_allclose(_d_interp(knot + half - 1e-9, s), right, atol=1e-6)
        np.testing.assert_allclose(_d_interp(knot + half + 1e-9, s), right, rtol=1e-12)
        # Value at the knot: linear value + kink * (s/2)^2 / (2 s) = kink * s / 8.
        np.testing.assert_allclose(
            interp1d(knot, XP, FP, smoothing=s), FP[k + 1] + (right - left) * s / 8.0, rtol=1e-13
        )


def test_interp1d_smoothing_vector_valued_matches_scalar():
    fp2 = np.stack([FP, -3.0 * FP], axis=1)
    x = np.linspace(-0.5, 5.5, 301)
    y = interp1d(x, XP, fp2, smoothing=0.3)
    np.testing.assert_allclose(y[:, 0], interp1d(x, XP, FP, smoothing=0.3), rtol=1e-14)
    np.testing.assert_allclose(
        y[:, 1], interp1d(x, XP, -3.0 * FP, smoothing=0.3), rtol=1e-14, atol=1e-14
    )


def test_interp1d_vmap_and_eager_match_jit():
    x = jnp.linspace(-1.0, 6.0, 11)
    f = jax.jit(jax.vmap(lambda v: N.interp1d(v, XP, FP, smoothing=0.1)))
    ref = interp1d(x, XP, FP, smoothing=0.1)
    np.testing.assert_allclose(f(x), ref, rtol=1e-15)
    np.testing.assert_allclose(N.interp1d(x, XP, FP), interp1d(x, XP, FP), rtol=1e-15)
    fp = np.array([[0.0, 2.0], [1.0, 5.0]])
    np.testing.assert_allclose(N.smooth_max(fp, 3.0), smooth_max(fp, 3.0), rtol=1e-15)


# --- interp_table ----------------------------------------------------------------------------


def test_interp_table_bilinear_against_scipy():
    xp = np.array([0.0, 0.3, 1.0, 2.5])
    yp = np.array([-1.0, 0.0, 0.5, 2.0, 4.0])
    fp = RNG.normal(size=(4, 5))
    ref = RegularGridInterpolator((xp, yp), fp, method="linear")
    x = RNG.uniform(-1.0, 3.5, size=300)
    y = RNG.uniform(-2.0, 5.0, size=300)
    expected = ref(np.stack([np.clip(x, xp[0], xp[-1]), np.clip(y, yp[0], yp[-1])], axis=-1))
    np.testing.assert_allclose(interp_table(x, y, xp, yp, fp), expected, rtol=1e-13, atol=1e-14)
    # Exact on the knots.
    X, Y = np.meshgrid(xp, yp, indexing="ij")
    np.testing.assert_allclose(interp_table(X, Y, xp, yp, fp), fp, rtol=1e-15, atol=1e-15)


def test_interp_table_hand_case_and_grad():
    xp, yp = np.array([0.0, 2.0]), np.array([0.0, 1.0])
    fp = np.array([[1.0, 3.0], [5.0, 11.0]])
    # f(1, 0.25): along x at y=0 -> 3, at y=1 -> 7; then 3 + 0.25 * 4 = 4.
    np.testing.assert_allclose(interp_table(1.0, 0.25, xp, yp, fp), 4.0, rtol=1e-15)
    gx, gy = jax.jit(jax.grad(N.interp_table, argnums=(0, 1)))(1.0, 0.25, xp, yp, fp)
    np.testing.assert_allclose([gx, gy], [0.75 * 2.0 + 0.25 * 4.0, 4.0], rtol=1e-15)


# --- knee_clip / smooth_max ------------------------------------------------------------------


def test_knee_clip_is_exact_inside_its_knee_and_c2_beyond():
    limit, knee = 2.5, 0.8
    x = np.linspace(-50.0, 50.0, 10001)
    y = np.asarray(N.knee_clip(x, limit))
    inside = np.abs(x) <= knee * limit
    np.testing.assert_array_equal(y[inside], x[inside])  # a hard limit's values inside
    k, w = knee * limit, (1 - knee) * limit
    beyond = np.sign(x) * (k + w * np.tanh((np.abs(x) - k) / w))
    np.testing.assert_allclose(y[~inside], beyond[~inside], rtol=1e-15)
    assert np.all(np.abs(y) <= limit) and np.all(np.diff(y) >= -1e-15)  # monotone
    assert float(N.knee_clip(2.5, limit)) == pytest.approx(k + w * np.tanh(1.0))  # 0.952 L
    np.testing.assert_allclose(N.knee_clip(-x, limit), -y, rtol=1e-15)  # odd
    # C2 at the knee: slope 1 and no curvature from both sides; finite derivatives at 0.
    d1, d2 = jax.grad(N.knee_clip), jax.grad(jax.grad(N.knee_clip))
    for at in (k * (1 - 1e-12), k * (1 + 1e-12), -k * (1 + 1e-12)):
        assert float(d1(at, limit)) == pytest.approx(1.0, abs=1e-10)
        assert abs(float(d2(at, limit))) < 1e-9
    assert float(d1(0.0, limit)) == 1.0


def test_smooth_max_bounds():
    x = RNG.normal(size=(50, 7))
    for k in (0.5, 10.0, 1e3):
        y = np.asarray(smooth_max(x, k))
        assert y.shape == (50,)
        m = x.max(axis=-1)
        assert np.all(y >= m - 1e-12)
        assert np.all(y <= m + np.log(7) / k + 1e-12)
    # Equal entries: exactly max + log(n)/k.
    np.testing.assert_allclose(smooth_max(jnp.ones(4), 2.0), 1.0 + np.log(4) / 2.0, rtol=1e-15)
    assert smooth_max(x, 1.0, axis=0).shape == (7,)


# --- checks ----------------------------------------------------------------------------------


def test_require_x64_passes():
    N.require_x64()
    assert jnp.asarray(1.0).dtype == jnp.float64


@pytest.mark.parametrize(
    "check, bad",
    [
        (N.check_finite, np.nan),
        (N.check_finite, [1.0, np.inf]),
        (N.check_positive, 0.0),
        (N.check_positive, [1.0, -1.0]),
        (N.check_positive, np.nan),
        (N.check_nonnegative, -1e-9),
        (N.check_nonnegative, np.nan),
    ],
)
def test_value_checks_raise_naming_argument(check, bad):
    with pytest.raises(ValueError, match="my_arg"):
        check("my_arg", bad)
    with pytest.raises(ValueError, match="my_arg"):
        check("my_arg", jnp.asarray(bad))


@pytest.mark.parametrize(
    "check, good",
    [
        (N.check_finite, [0.0, -1.0]),
        (N.check_positive, [1e-300, 2.0]),
        (N.check_nonnegative, [0.0, 1.0]),
    ],
)
def test_value_checks_accept_good_values(check, good):
    check("my_arg", good)
    check("my_arg", jnp.asarray(good))


def test_check_in_range():
    N.check_in_range("lat", [-1.0, 0.0, 1.0], -1.0, 1.0)
    for bad in (1.0 + 1e-12, -2.0, np.nan):
        with pytest.raises(ValueError, match="lat"):
            N.check_in_range("lat", bad, -1.0, 1.0)


def test_check_shape():
    N.check_shape("v", np.zeros(3), (3,))
    N.check_shape("v", np.zeros((5, 2, 3)), (3,))  # leading batch axes allowed
    N.check_shape("t", np.zeros((4, 7)), (None, 7))
    for bad, shape in ((np.zeros(4), (3,)), (np.zeros(()), (3,)), (np.zeros((3, 2)), (3, 3))):
        with pytest.raises(ValueError, match="vec_name"):
            N.check_shape("vec_name", bad, shape)


def test_check_option():
    N.check_option("mode", "a", {"a", "b"})
    with pytest.raises(ValueError, match="mode"):
        N.check_option("mode", "c", {"a", "b"})


def test_checks_do_nothing_on_tracers():
    def f(x):
        N.check_finite("x", x)
        N.check_positive("x", x)
        N.check_nonnegative("x", x)
        N.check_in_range("x", x, 0.0, 1.0)
        N.check_shape("x", x, ())
        return 2.0 * x

    for bad in (-5.0, np.nan):
        np.testing.assert_equal(float(jax.jit(f)(bad)), 2.0 * bad)
    np.testing.assert_allclose(jax.vmap(f)(jnp.array([-1.0, 3.0])), [-2.0, 6.0])
    np.testing.assert_allclose(jax.grad(f)(-1.0), 2.0)


def test_is_concrete():
    assert N.is_concrete(1.0)
    assert N.is_concrete(jnp.ones(2))
    assert N.is_concrete({"a": np.ones(2), "b": jnp.zeros(())})
    seen = []
    jax.jit(lambda x: seen.append(N.is_concrete(x)) or x)(1.0)
    jax.vmap(lambda x: seen.append(N.is_concrete({"a": x})) or x)(jnp.ones(2))
    assert seen == [False, False]
