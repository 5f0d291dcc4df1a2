"""Gradient-safe numerics and input checks shared by every model.

Everything here is a pure function of arrays that works under `jax.jit`, `jax.vmap` and
`jax.grad`, with finite values *and* finite gradients at the points where the naive formula
is singular (a zero vector, the origin of atan2, a table knot).

The `check_*` helpers validate inputs eagerly: they raise a `ValueError` naming the argument
when the value is concrete (plain Python/NumPy/JAX arrays) and do nothing when it is a tracer,
so the same constructor runs inside `jit`/`vmap` without host callbacks.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

__all__ = [
    "safe_norm",
    "safe_normalize",
    "safe_sqrt",
    "safe_atan2",
    "searchsorted",
    "clamp",
    "wrap_angle",
    "interp1d",
    "interp_table",
    "knee_clip",
    "smooth_max",
    "require_x64",
    "is_concrete",
    "check_finite",
    "check_positive",
    "check_nonnegative",
    "check_shape",
    "check_in_range",
    "check_knots",
    "check_option",
    "output_grid",
]


def safe_sqrt(x: ArrayLike) -> Array:
    """sqrt(x) for x >= 0 with a zero (not infinite) gradient at x = 0."""
    x = jnp.asarray(x)
    ok = x > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)


def safe_norm(x: ArrayLike, axis: int = -1, keepdims: bool = False) -> Array:
    """Euclidean norm |x| along `axis`; value 0 and gradient 0 at x = 0 (never NaN)."""
    x = jnp.asarray(x)
    return safe_sqrt(jnp.sum(x * x, axis=axis, keepdims=keepdims))


def safe_normalize(x: ArrayLike, axis: int = -1) -> Array:
    """x / |x| along `axis`; the zero vector maps to the zero vector with zero gradient."""
    x = jnp.asarray(x)
    n = safe_norm(x, axis=axis, keepdims=True)
    ok = n > 0
    return jnp.where(ok, x / jnp.where(ok, n, 1.0), 0.0)


@jax.custom_jvp
def _atan2(y, x):
    return jnp.arctan2(y, x)


@_atan2.defjvp
def _atan2_jvp(primals, tangents):
    # atan2's own derivative, (x dy - y dx) / (x^2 + y^2), but 0 where the squares underflow
    # (|x|, |y| below ~1e-154), where JAX's rule gives 0/0.
    (y, x), (dy, dx) = primals, tangents
    r2 = x * x + y * y
    ok = r2 > 0
    return jnp.arctan2(y, x), jnp.where(ok, (x * dy - y * dx) / jnp.where(ok, r2, 1.0), 0.0)


def safe_atan2(y: ArrayLike, x: ArrayLike) -> Array:
    """atan2(y, x) with value 0 and zero gradient at the origin (y = x = 0), and finite
    gradients down to the smallest floats."""
    y, x = jnp.asarray(y), jnp.asarray(x)
    ok = (x != 0) | (y != 0)
    return jnp.where(ok, _atan2(jnp.where(ok, y, 0.0), jnp.where(ok, x, 1.0)), 0.0)


def solve3(a: ArrayLike, b: ArrayLike) -> Array:
    """x with a @ x = b for one 3 x 3 matrix `a` (non-singular), by its adjugate.

    Three cross products and a division: on CPU far cheaper than `jnp.linalg.solve`, whose
    LU factorisation and triangular solves are LAPACK calls (each a separate operation of
    the compiled program), and so is its derivative. Relative error ~ cond(a) x eps: for an
    inertia matrix (cond ~ 1e3) about 1e-13.
    """
    a, b = jnp.asarray(a), jnp.asarray(b)
    c0, c1, c2 = jnp.cross(a[1], a[2]), jnp.cross(a[2], a[0]), jnp.cross(a[0], a[1])
    return (c0 * b[0] + c1 * b[1] + c2 * b[2]) / jnp.dot(a[0], c0)


COMPARE_ALL_MAX = 64
"""Tables up to this many knots are searched by comparing against every knot; larger ones in
two levels (blocks of ~sqrt(n) knots, then the knots of one block)."""


def searchsorted(knots: ArrayLike, x: ArrayLike, side: str = "right") -> Array:
    """`jnp.searchsorted(knots, x, side)` (knots sorted, 1-D) without a loop.

    JAX's default binary search is a `while` loop of log2(n) iterations. On XLA's CPU
    runtime as it runs by default, every iteration launches its own small kernels, and the
    run time of launchjax's vector field was dominated by such launches: the Falcon 9 vector
    field had nine of these loops (aerodynamic, atmosphere, schedule and thrust tables).
    (Measured before launchjax compiled its loops whole, `launchjax.xla_flags`; not
    re-measured since.) Here a table of up to
    `COMPARE_ALL_MAX` knots is compared against every knot (one fused kernel). A larger one
    (the upper atmosphere's 867) is searched in two levels: the first knot of each block of
    b ~ sqrt(n) knots, then the b knots of the block found; 2 sqrt(n) comparisons per query,
    which keeps a vmapped batch's work small too.
    """
    knots, x = jnp.asarray(knots), jnp.asarray(x)
    n = knots.shape[0]

    def count(table, v):
        return jnp.searchsorted(table, v, side=side, method="compare_all")

    if n <= COMPARE_ALL_MAX:
        return count(knots, x)
    b = math.isqrt(n - 1) + 1
    blocks = -(-n // b)
    # Pads of +inf after the last knot: they compare above every finite query; the count is
    # clipped to n for x = +inf or NaN, which compare above them too (NaN sorts last).
    padded = jnp.concatenate([knots, jnp.full(blocks * b - n, jnp.inf, dtype=knots.dtype)])
    table = padded.reshape(blocks, b)
    block = jnp.maximum(count(table[:, 0], x) - 1, 0)
    # Each query against its own block's knots (jnp.searchsorted's comparisons, per query).
    within = jnp.vectorize(count, signature="(b),()->()")(table[block], x)
    return jnp.minimum(block * b + within, n)


def clamp(x: ArrayLike, lo: ArrayLike, hi: ArrayLike) -> Array:
    """x clamped to [lo, hi] with derivative 1 on the closed interval (its ends included)
    and 0 outside. `jnp.clip` gives 1/2 at an end: a table queried exactly at its first or
    last knot (a mass table at the lift-off or burnout mass) had half its slope there."""
    return jnp.where(x < lo, lo, jnp.where(x > hi, hi, x))


def wrap_angle(x):
    """Angles [rad] wrapped to [-pi, pi) (NumPy or JAX arrays alike)."""
    return (x + np.pi) % (2.0 * np.pi) - np.pi


def interp1d(x: ArrayLike, xp: ArrayLike, fp: ArrayLike, smoothing: float = 0.0) -> Array:
    """Linear interpolation of fp(xp) at x, clamped to the end values outside [xp0, xpN].

    Args:
        x: query points, any shape.
        xp: strictly increasing knots, shape (n,).
        fp: values at the knots, shape (n,) or (n, ...) for vector-valued tables.
        smoothing: width (in units of x) of a quadratic blend around each interior knot;
            0 gives the exact piecewise-linear interpolant, > 0 a C1 curve that equals it
            outside the blend zones (width must be below half the smallest knot spacing).

    Returns:
        Interpolated values, shape x.shape + fp.shape[1:].
    """
    x, xp, fp = jnp.asarray(x), jnp.asarray(xp), jnp.asarray(fp)
    n = xp.shape[0]
    xc = clamp(x, xp[0], xp[-1])
    idx = jnp.clip(searchsorted(xp, xc, side="right") - 1, 0, n - 2)
    x0, x1 = xp[idx], xp[idx + 1]
    w = (xc - x0) / (x1 - x0)
    w = w.reshape(w.shape + (1,) * (fp.ndim - 1))
    y = fp[idx] * (1.0 - w) + fp[idx + 1] * w
    if smoothing > 0.0 and n > 2:
        # Replace each interior kink c*relu(x - k) by a C1 quadratic over |x - k| < s/2:
        # y += c * (s/2 - |d|)^2 / (2 s) inside the zone, which equals y_lin outside it.
        bshape = (-1,) + (1,) * (fp.ndim - 1)
        slopes = (fp[1:] - fp[:-1]) / (xp[1:] - xp[:-1]).reshape(bshape)
        kinks = slopes[1:] - slopes[:-1]  # (n - 2, ...)
        d = jnp.abs(xc[..., None] - xp[1:-1])  # x.shape + (n - 2,)
        half = 0.5 * smoothing
        bump = jnp.where(d < half, (half - jnp.minimum(d, half)) ** 2 / (2.0 * smoothing), 0.0)
        y = y + jnp.tensordot(bump, kinks, axes=([-1], [0]))
    return y


def interp_table(x: ArrayLike, y: ArrayLike, xp: ArrayLike, yp: ArrayLike, fp: ArrayLike) -> Array:
    """Bilinear interpolation of a 2-D table fp[i, j] = f(xp[i], yp[j]), clamped at the edges."""
    x, y = jnp.asarray(x), jnp.asarray(y)
    xp, yp, fp = jnp.asarray(xp), jnp.asarray(yp), jnp.asarray(fp)

    def locate(v, knots):
        vc = clamp(v, knots[0], knots[-1])
        i = jnp.clip(searchsorted(knots, vc, side="right") - 1, 0, knots.shape[0] - 2)
        return i, (vc - knots[i]) / (knots[i + 1] - knots[i])

    i, u = locate(x, xp)
    j, v = locate(y, yp)
    return (
        fp[i, j] * (1 - u) * (1 - v)
        + fp[i + 1, j] * u * (1 - v)
        + fp[i, j + 1] * (1 - u) * v
        + fp[i + 1, j + 1] * u * v
    )


def knee_clip(x: ArrayLike, limit: ArrayLike, knee: float = 0.8) -> Array:
    """Saturation that is exact inside the limit's knee and smooth beyond it.

    x itself while |x| <= knee limit; beyond, sign(x) (k + w tanh((|x| - k) / w)) with
    k = knee limit and w = limit - k: slope 1 and zero curvature at the knee (C2), |result|
    < limit, reaching limit - 0.048 limit at |x| = limit (knee 0.8). A limiter whose commands
    inside the knee pass unchanged, as a hard limit's do, with a smooth approach to it (a
    hard clip's kink would cost the solver steps and its derivative there is undefined).
    """
    x, limit = jnp.asarray(x), jnp.asarray(limit)
    k = knee * limit
    w = limit - k
    size = jnp.abs(x)
    beyond = jnp.sign(x) * (k + w * jnp.tanh((size - k) / w))
    return jnp.where(size <= k, x, beyond)


def smooth_max(x: ArrayLike, sharpness: float, axis: int = -1) -> Array:
    """Log-sum-exp soft maximum along `axis`: max(x) <= result <= max(x) + log(n)/sharpness."""
    x = jnp.asarray(x)
    return jax.scipy.special.logsumexp(sharpness * x, axis=axis) / sharpness


# --- Input checks ---------------------------------------------------------------------------


def require_x64() -> None:
    """Raise if JAX's float64 mode is off (launchjax turns it on when imported)."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError(
            "launchjax needs float64: jax_enable_x64 is off. ECI positions (~6.4e6 m) cannot be "
            "held in float32. Do not disable it after importing launchjax, or set "
            "JAX_ENABLE_X64=1."
        )


def is_concrete(x) -> bool:
    """True when x holds concrete values (not a JAX tracer inside jit/vmap/grad)."""
    leaves = jax.tree_util.tree_leaves(x)
    return not any(isinstance(leaf, jax.core.Tracer) for leaf in leaves)


def _concrete(x):
    return np.asarray(x) if is_concrete(x) else None


def check_finite(name: str, x) -> None:
    """Raise ValueError naming `name` if concrete x holds NaN or infinity."""
    v = _concrete(x)
    if v is not None and v.dtype.kind in "fc" and not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be finite, got {v!r}")


def check_positive(name: str, x) -> None:
    """Raise ValueError naming `name` unless concrete x is finite and > 0 everywhere."""
    check_finite(name, x)
    v = _concrete(x)
    if v is not None and not np.all(v > 0):
        raise ValueError(f"{name} must be > 0, got {v!r}")


def check_nonnegative(name: str, x) -> None:
    """Raise ValueError naming `name` unless concrete x is finite and >= 0 everywhere."""
    check_finite(name, x)
    v = _concrete(x)
    if v is not None and not np.all(v >= 0):
        raise ValueError(f"{name} must be >= 0, got {v!r}")


def check_in_range(name: str, x, lo: float, hi: float) -> None:
    """Raise ValueError naming `name` unless concrete x lies in [lo, hi] everywhere."""
    check_finite(name, x)
    v = _concrete(x)
    if v is not None and not np.all((v >= lo) & (v <= hi)):
        raise ValueError(f"{name} must lie in [{lo}, {hi}], got {v!r}")


def check_shape(name: str, x, shape: tuple) -> None:
    """Raise ValueError naming `name` unless x's trailing axes equal `shape`.

    Leading (batch) axes are allowed. A `None` in `shape` matches any length.
    """
    s = np.shape(x)
    ok = len(s) >= len(shape) and all(
        want is None or got == want for got, want in zip(s[len(s) - len(shape) :], shape)
    )
    if not ok:
        want = "(..., " + ", ".join("n" if d is None else str(d) for d in shape) + ")"
        raise ValueError(f"{name} must have shape {want}, got shape {s}")


def check_knots(name: str, knots, values=None, values_name: str = "values") -> None:
    """Raise ValueError unless `knots` is a strictly increasing 1-D array of >= 2 finite
    entries and, when given, `values` has one entry per knot along its first axis."""
    k = np.asarray(knots) if is_concrete(knots) else None
    if np.ndim(knots) != 1 or np.shape(knots)[0] < 2:
        raise ValueError(f"{name} must be a 1-D array of length >= 2, got shape {np.shape(knots)}")
    check_finite(name, knots)
    if k is not None and not np.all(np.diff(k) > 0):
        raise ValueError(f"{name} must be strictly increasing, got {k.tolist()}")
    if values is not None:
        if np.ndim(values) < 1 or np.shape(values)[0] != np.shape(knots)[0]:
            raise ValueError(
                f"{values_name} must have equal length to {name} ({np.shape(knots)[0]}), "
                f"got shape {np.shape(values)}"
            )
        check_finite(values_name, values)


def check_option(name: str, value, allowed) -> None:
    """Raise ValueError naming `name` unless `value` is one of `allowed`."""
    if value not in allowed:
        raise ValueError(f"{name} must be one of {sorted(allowed)!r}, got {value!r}")


MAX_OUTPUT_TIMES = 1_000_000
"""The most output times `output_grid` makes (a flight's saved states are ~20 floats each: a
million of them are 160 MB, before the diagnostics computed from them)."""


def output_grid(t0: float, t1: float, step: float, where: str = "step") -> np.ndarray:
    """Output times t0, t0 + step, ... and t1 itself: the last interval is shorter when the
    span is not a whole number of steps (within round-off, 1e-9 of a step).

    Raises ValueError, naming `where`, when that is more than `MAX_OUTPUT_TIMES` times
    (before the array is made: a step of 1e-9 s over a flight asked for hundreds of GB)."""
    n = max(math.ceil((t1 - t0) / step - 1e-9), 0)
    if not n < MAX_OUTPUT_TIMES:
        raise ValueError(
            f"{where} = {step!r} gives {n + 1:.3g} output times over [{t0}, {t1}] s: "
            f"at most {MAX_OUTPUT_TIMES} (a step >= {(t1 - t0) / (MAX_OUTPUT_TIMES - 1):.3g} s)"
        )
    return np.minimum(t0 + step * np.arange(n + 1), t1)
