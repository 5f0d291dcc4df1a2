"""Statistics of Monte Carlo dispersion results: summaries, ellipses and confidence bounds.

Host-side NumPy/SciPy, applied to the per-run numbers a Monte Carlo campaign produces (one
value per simulated flight). Three families:

- Summaries: `describe` (n, mean, std, min, max, percentiles) of one column and
  `summarize_columns` of every numeric column of a table.
- Dispersion ellipses: `covariance_ellipse` from a 2x2 covariance and `dispersion_ellipse`
  from samples (e.g. impact points, insertion errors), as an `Ellipse` with its Gaussian
  probability content. For a 2-D Gaussian the probability inside the Mahalanobis contour
  d = k is P = 1 - exp(-k^2 / 2), so the "3-sigma" ellipse holds 98.89 %, not 99.73 %.
- Requirement verification by binomial and order statistics, following Hanson & Beard,
  "Applying Monte Carlo Simulation to Launch Vehicle Design and Requirements Verification",
  NASA/TP-2010-216447 (2010): `success_lower_bound` (one-sided Clopper-Pearson bound),
  `required_samples` (how many runs verify a probability at a confidence, e.g. 1705 runs
  with no failure show 99.865 % at 90 %), `order_statistic_bound` (distribution-free
  tolerance bound from the sorted samples), `requirement_check` (a "value <= limit"
  requirement) and `failure_rate`.

Samples are 1-D arrays. Where a function takes ``mask`` (boolean, same shape, True = the
sample counts, e.g. the flight succeeded), excluded samples are ignored, including any NaN
they hold; a NaN among included samples raises ValueError. Every invalid argument raises
ValueError naming the argument and its allowed range.
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Mapping, Sequence

import numpy as np
from jaxtyping import Bool, Float
from numpy.typing import ArrayLike

# scipy.stats is imported by the functions that use it: at module level it cost 0.5 s of every
# `import launchjax`.

__all__ = [
    "Ellipse",
    "covariance_ellipse",
    "describe",
    "dispersion_ellipse",
    "failure_rate",
    "order_statistic_bound",
    "required_samples",
    "requirement_check",
    "success_lower_bound",
    "summarize_columns",
]

DEFAULT_PERCENTILES = (0.135, 1, 5, 50, 95, 99, 99.865)


# --- input checks -------------------------------------------------------------------------


def _included(
    values: ArrayLike, mask: ArrayLike | None, name: str = "values", *, allow_inf: bool = False
) -> Float[np.ndarray, " n"]:
    """The included samples of a 1-D real array as float64, NaN (and inf unless allowed) refused."""
    x = np.asarray(values)
    if x.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array of samples, got shape {x.shape}")
    if x.dtype.kind not in "iuf":
        raise ValueError(f"{name} must hold real numbers, got dtype {x.dtype}")
    x = x.astype(np.float64)
    if mask is not None:
        m = np.asarray(mask)
        if m.dtype != np.bool_:
            raise ValueError(f"mask must be boolean (True = sample counts), got dtype {m.dtype}")
        if m.shape != x.shape:
            raise ValueError(f"mask shape {m.shape} does not match {name} shape {x.shape}")
        x = x[m]
    n_nan = int(np.count_nonzero(np.isnan(x)))
    if n_nan:
        raise ValueError(f"{name} holds {n_nan} NaN among its {x.size} included samples")
    n_inf = int(np.count_nonzero(np.isinf(x)))
    if n_inf and not allow_inf:
        raise ValueError(
            f"{name} holds {n_inf} infinite values among its {x.size} included samples"
        )
    return x


def _open_unit(value, name: str) -> float:
    """A probability strictly between 0 and 1."""
    try:
        p = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be in (0, 1), got {value!r}") from None
    if not 0.0 < p < 1.0:
        raise ValueError(f"{name} must be in (0, 1), got {value!r}")
    return p


def _count(value, name: str, minimum: int) -> int:
    """An integer >= minimum (Python, NumPy or 0-d JAX integer; bool and float refused)."""
    try:
        if isinstance(value, bool | np.bool_):
            raise TypeError
        k = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}") from None
    if k < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {k}")
    return k


def _side(side) -> str:
    if side not in ("upper", "lower"):
        raise ValueError(f"side must be 'upper' or 'lower', got {side!r}")
    return side


# --- summaries ----------------------------------------------------------------------------


def describe(
    values: ArrayLike,
    mask: ArrayLike | None = None,
    percentiles: Sequence[float] = DEFAULT_PERCENTILES,
) -> dict:
    """Sample size, mean, standard deviation, extremes and percentiles of one column.

    std is the sample standard deviation (ddof = 1; NaN for a single sample). Percentiles
    use NumPy's default linear interpolation between order statistics; their keys are
    ``f"p{q:g}"``: "p0.135", "p1", "p50", "p99.865". p0.135 and p99.865 are the Gaussian
    -3 sigma and +3 sigma points.

    Args:
        values: (n,) samples, any unit (the results carry the same unit).
        mask: optional (n,) boolean, True = sample counts.
        percentiles: percentiles to report, each in [0, 100].

    Returns:
        dict with n (int) and float mean, std, min, max, p<q>...

    >>> d = describe([1.0, 2.0, 3.0, 4.0, 100.0], mask=[True, True, True, True, False])
    >>> d["n"], d["mean"], d["p50"], d["max"]
    (4, 2.5, 2.5, 4.0)
    """
    x = _included(values, mask)
    q = np.asarray(percentiles, dtype=np.float64)
    if q.ndim != 1 or not np.all((q >= 0.0) & (q <= 100.0)):
        raise ValueError(f"percentiles must be a sequence of numbers in [0, 100], got {q}")
    if x.size == 0:
        raise ValueError("values has no included samples (all masked out or empty)")
    out = {
        "n": int(x.size),
        "mean": float(np.mean(x)),
        "std": float(np.std(x, ddof=1)) if x.size > 1 else math.nan,
        "min": float(np.min(x)),
        "max": float(np.max(x)),
    }
    out.update({f"p{qi:g}": float(v) for qi, v in zip(q, np.percentile(x, q))})
    return out


def summarize_columns(
    table: Mapping[str, ArrayLike],
    mask: ArrayLike | None = None,
    columns: Sequence[str] | None = None,
) -> dict[str, dict]:
    """`describe` of each numeric column of a table of per-run results.

    Without ``columns``, every 1-D integer or float column is summarized and the others
    (strings, booleans such as success flags, per-run vectors) are skipped. Columns named
    in ``columns`` must exist and be 1-D numeric.

    Args:
        table: column name -> (n,) per-run values.
        mask: optional (n,) boolean, True = run counts (e.g. the flight succeeded).
        columns: optional names to summarize, in this order.

    Returns:
        column name -> describe() dict, in table (or ``columns``) order.
    """
    if not isinstance(table, Mapping):
        raise ValueError(f"table must be a mapping of column name -> array, got {type(table)}")

    def numeric(v) -> bool:
        a = np.asarray(v)
        return a.ndim == 1 and a.dtype.kind in "iuf"

    if columns is None:
        names = [k for k, v in table.items() if numeric(v)]
    else:
        names = list(columns)
        missing = [k for k in names if k not in table]
        if missing:
            raise ValueError(f"columns not in table: {missing}; table has {list(table)}")
        bad = [k for k in names if not numeric(table[k])]
        if bad:
            raise ValueError(f"columns must be 1-D integer or float, these are not: {bad}")
    out = {}
    for name in names:
        try:
            out[name] = describe(table[name], mask)
        except ValueError as err:
            raise ValueError(f"column {name!r}: {err}") from err
    return out


# --- dispersion ellipses ------------------------------------------------------------------


@dataclasses.dataclass(frozen=True, eq=False)
class Ellipse:
    """A 2-D dispersion ellipse: the Mahalanobis contour d = n_sigma of a covariance.

    Attributes:
        center: (2,) centre, in the unit of the data.
        semi_axes: (2,) semi-major then semi-minor axis length, unit of the data.
        angle_rad: angle of the major axis from the +x axis, counter-clockwise, in
            (-pi/2, pi/2] [rad]; 0 for a circle.
        probability: Gaussian probability content 1 - exp(-n_sigma^2 / 2).
        n_sigma: the scale k of the contour (Mahalanobis distance).
        n_points: default number of boundary points from `points`.
    """

    center: Float[np.ndarray, "2"]
    semi_axes: Float[np.ndarray, "2"]
    angle_rad: float
    probability: float
    n_sigma: float
    n_points: int = 181

    def __post_init__(self):
        for name in ("center", "semi_axes"):
            a = np.array(getattr(self, name), dtype=np.float64)
            if a.shape != (2,) or not np.all(np.isfinite(a)):
                raise ValueError(f"{name} must be finite with shape (2,), got {a.tolist()}")
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "n_points", _count(self.n_points, "n_points", 3))
        if not self.semi_axes[0] >= self.semi_axes[1] >= 0.0:
            raise ValueError(f"semi_axes must be major >= minor >= 0, got {self.semi_axes}")
        if not -math.pi / 2 < self.angle_rad <= math.pi / 2:
            raise ValueError(f"angle_rad must be in (-pi/2, pi/2], got {self.angle_rad}")

    def _axes_frame(self, xy: Float[np.ndarray, "... 2"]) -> tuple[np.ndarray, np.ndarray]:
        d = np.asarray(xy, dtype=np.float64) - self.center
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        return c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]

    def points(self, n: int | None = None) -> Float[np.ndarray, "n 2"]:
        """(n, 2) points on the boundary, counter-clockwise from the +major vertex; the last
        repeats the first so that the curve plots closed. n defaults to ``n_points``."""
        n = self.n_points if n is None else _count(n, "n", 3)
        t = np.linspace(0.0, 2.0 * math.pi, n)
        u, v = self.semi_axes[0] * np.cos(t), self.semi_axes[1] * np.sin(t)
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        return self.center + np.stack([c * u - s * v, s * u + c * v], axis=-1)

    def contains(self, xy: ArrayLike) -> Bool[np.ndarray, "..."]:
        """Whether each (..., 2) point has Mahalanobis distance <= n_sigma (to rounding).

        A degenerate ellipse (zero minor axis, from a singular covariance) contains the points
        of its major-axis segment, to a relative 1e-12 of the major axis.
        """
        xy = np.asarray(xy, dtype=np.float64)
        if xy.ndim == 0 or xy.shape[-1] != 2:
            raise ValueError(f"xy must have shape (..., 2), got {xy.shape}")
        major, minor = self.semi_axes
        u, v = self._axes_frame(xy)
        r2 = _scaled_sq(u, major) + _scaled_sq(v, max(minor, 1e-12 * major))
        return r2 <= 1.0 + 1e-12


def _scaled_sq(t: np.ndarray, axis: float) -> np.ndarray:
    """(t / axis)^2, with 0/0 = 0 and t/0 = inf for a zero-length axis."""
    if axis > 0.0:
        return (t / axis) ** 2
    return np.where(t == 0.0, 0.0, np.inf)


def _scale(n_sigma: float | None, probability: float | None) -> tuple[float, float]:
    """(k, P) from n_sigma = k or probability P = 1 - exp(-k^2 / 2); default k = 3."""
    if probability is not None:
        if n_sigma is not None:
            raise ValueError("give n_sigma or probability, not both")
        p = _open_unit(probability, "probability")
        return math.sqrt(-2.0 * math.log1p(-p)), p
    k = 3.0 if n_sigma is None else float(n_sigma)
    if not (math.isfinite(k) and k > 0.0):
        raise ValueError(f"n_sigma must be finite and > 0, got {n_sigma!r}")
    return k, -math.expm1(-0.5 * k * k)


def covariance_ellipse(
    cov: ArrayLike,
    center: ArrayLike = (0.0, 0.0),
    n_sigma: float | None = None,
    probability: float | None = None,
    n_points: int = 181,
) -> Ellipse:
    """The ellipse (p - c)^T cov^-1 (p - c) = k^2 of a 2x2 covariance.

    With eigenvalues l1 >= l2 of cov the semi-axes are k sqrt(l1), k sqrt(l2), and the major
    axis lies at angle 1/2 atan2(2 c_xy, c_xx - c_yy). For a Gaussian the ellipse holds
    P = 1 - exp(-k^2 / 2) (chi-square with 2 degrees of freedom).

    Args:
        cov: (2, 2) symmetric positive semi-definite covariance, unit of the data squared.
        center: (2,) centre, unit of the data.
        n_sigma: the scale k (default 3 when ``probability`` is not given).
        probability: content P in (0, 1) instead of n_sigma: k = sqrt(-2 ln(1 - P)).
        n_points: default number of boundary points of `Ellipse.points`, >= 3.

    >>> e = covariance_ellipse([[4.0, 0.0], [0.0, 1.0]])
    >>> e.semi_axes.tolist(), e.angle_rad, round(e.probability, 5)
    ([6.0, 3.0], 0.0, 0.98889)
    """
    k, p = _scale(n_sigma, probability)
    cov = np.asarray(cov, dtype=np.float64)
    if cov.shape != (2, 2) or not np.all(np.isfinite(cov)):
        raise ValueError(f"cov must be a finite (2, 2) array, got {cov.tolist()}")
    scale = float(np.max(np.abs(cov)))
    if abs(cov[0, 1] - cov[1, 0]) > 1e-9 * scale:
        raise ValueError(f"cov must be symmetric, got {cov.tolist()}")
    cxx, cxy, cyy = cov[0, 0], 0.5 * (cov[0, 1] + cov[1, 0]), cov[1, 1]
    mid, rad = 0.5 * (cxx + cyy), math.hypot(0.5 * (cxx - cyy), cxy)
    l_major, l_minor = mid + rad, mid - rad
    if l_minor < -1e-12 * max(abs(l_major), abs(l_minor)):
        raise ValueError(
            f"cov must be symmetric positive semi-definite, its smallest eigenvalue is "
            f"{l_minor:.6g}: {cov.tolist()}"
        )
    # + 0.0 turns -0.0 into 0.0, so atan2 stays in (-pi, pi] and the angle in (-pi/2, pi/2].
    angle = 0.5 * math.atan2(2.0 * cxy + 0.0, cxx - cyy)
    return Ellipse(
        center=center,
        semi_axes=(k * math.sqrt(l_major), k * math.sqrt(max(l_minor, 0.0))),
        angle_rad=angle,
        probability=p,
        n_sigma=k,
        n_points=n_points,
    )


def dispersion_ellipse(
    x: ArrayLike,
    y: ArrayLike,
    mask: ArrayLike | None = None,
    n_sigma: float | None = None,
    probability: float | None = None,
) -> Ellipse:
    """`covariance_ellipse` of samples: sample mean and sample covariance (ddof = 1).

    Args:
        x, y: (n,) coordinates of the samples, same unit (e.g. impact point east, north [m]).
        mask: optional (n,) boolean, True = sample counts; at least 3 must.
        n_sigma, probability: the scale, as in `covariance_ellipse` (default 3 sigma).
    """
    if np.shape(x) != np.shape(y):
        raise ValueError(f"x and y must have the same shape, got {np.shape(x)} and {np.shape(y)}")
    xs, ys = _included(x, mask, "x"), _included(y, mask, "y")
    if xs.size < 3:
        raise ValueError(f"dispersion_ellipse needs at least 3 included samples, got {xs.size}")
    cov = np.cov(np.stack([xs, ys]), ddof=1)
    return covariance_ellipse(cov, (xs.mean(), ys.mean()), n_sigma, probability)


# --- binomial and order statistics (Hanson & Beard 2010) ----------------------------------


def success_lower_bound(n: int, failures: int, confidence: float) -> float:
    """One-sided Clopper-Pearson lower confidence bound on the success probability.

    The p_L with P[Binomial(n, 1 - p_L) <= failures] = 1 - confidence, which is the
    (1 - confidence) quantile of Beta(n - failures, failures + 1); for no failures
    p_L = (1 - confidence)^(1/n), and p_L = 0 when every trial failed.

    Args:
        n: number of trials, >= 1.
        failures: failed trials, 0 <= failures <= n.
        confidence: in (0, 1), e.g. 0.9.

    >>> round(success_lower_bound(1705, 0, 0.9), 6)
    0.99865
    """
    from scipy import stats

    n = _count(n, "n", 1)
    failures = _count(failures, "failures", 0)
    if failures > n:
        raise ValueError(f"failures must be <= n = {n}, got {failures}")
    c = _open_unit(confidence, "confidence")
    if failures == n:
        return 0.0
    if failures == 0:
        return (1.0 - c) ** (1.0 / n)
    return float(stats.beta.ppf(1.0 - c, n - failures, failures + 1))


def required_samples(probability: float, confidence: float, failures: int = 0) -> int:
    """Smallest n whose ``failures`` failures show success probability >= ``probability``.

    The smallest n with success_lower_bound(n, failures, confidence) >= probability. With no
    failures n = ceil(ln(1 - confidence) / ln(probability)); the bound grows with n, so the
    general case is bracketed from a Poisson estimate and bisected.

    Args:
        probability: success probability to show, in (0, 1), e.g. 0.99865 (3 sigma).
        confidence: in (0, 1), e.g. 0.9.
        failures: failures allowed among the n samples, >= 0.

    >>> required_samples(0.99865, 0.9), required_samples(0.95, 0.95, failures=1)
    (1705, 93)
    """
    from scipy import stats

    p = _open_unit(probability, "probability")
    c = _open_unit(confidence, "confidence")
    f = _count(failures, "failures", 0)
    if f == 0:
        guess = math.ceil(math.log1p(-c) / math.log(p))
    else:  # failures ~ Poisson(n (1 - p)) for p near 1
        guess = math.ceil(stats.chi2.ppf(c, 2 * (f + 1)) / (2.0 * (1.0 - p)))

    def enough(n: int) -> bool:
        return success_lower_bound(n, f, c) >= p

    lo, hi = f, max(guess, f + 1)  # n = f (all failed) never shows anything
    while not enough(hi):
        lo, hi = hi, 2 * hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if enough(mid) else (mid, hi)
    return hi


def order_statistic_bound(
    values: ArrayLike,
    probability: float,
    confidence: float,
    side: str = "upper",
    mask: ArrayLike | None = None,
) -> dict:
    """Distribution-free tolerance bound: an order statistic bounding a quantile.

    For side "upper", the smallest m (1-based, ascending order) with
    P[x_(m) >= q_p] = binom.cdf(m - 1, n, p) >= confidence, where q_p is the true
    ``probability``-quantile: at least ``probability`` of the distribution lies at or below
    x_(m), with that confidence. For side "lower", the mirror: x_(n + 1 - m), below which at
    most 1 - probability lies. Exact for any continuous distribution. The sample maximum
    qualifies once n >= required_samples(probability, confidence), e.g. 59 samples for
    95 % / 95 %, 1705 for 99.865 % / 90 %.

    Args:
        values: (n,) samples; +-inf allowed (a diverged run), NaN not.
        probability: in (0, 1). confidence: in (0, 1).
        side: "upper" or "lower".
        mask: optional (n,) boolean, True = sample counts.

    Returns:
        dict(value, order (m, 1-based ascending), n, probability, confidence, side, met=True).

    >>> b = order_statistic_bound(np.arange(59.0), 0.95, 0.95)
    >>> b["value"], b["order"]
    (58.0, 59)
    """
    from scipy import stats

    side = _side(side)
    x = _included(values, mask, allow_inf=True)
    p = _open_unit(probability, "probability")
    c = _open_unit(confidence, "confidence")
    n = x.size
    m = 0 if n == 0 else int(stats.binom.ppf(c, n, p)) + 1  # ppf: smallest k, cdf(k) >= c
    while m > 1 and stats.binom.cdf(m - 2, n, p) >= c:
        m -= 1
    while n > 0 and stats.binom.cdf(m - 1, n, p) < c:
        m += 1
    if n == 0 or m > n:
        needed = max(required_samples(p, c), n + 1)
        raise ValueError(
            f"order_statistic_bound needs at least {needed} included samples for probability "
            f"{p:g} at confidence {c:g}, got {n}"
        )
    order = m if side == "upper" else n + 1 - m
    return {
        "value": float(np.sort(x)[order - 1]),
        "order": order,
        "n": n,
        "probability": p,
        "confidence": c,
        "side": side,
        "met": True,
    }


def requirement_check(
    values: ArrayLike,
    limit: float,
    side: str = "upper",
    probability: float = 0.99865,
    confidence: float = 0.9,
    mask: ArrayLike | None = None,
    *,
    extra_failures: int = 0,
) -> dict:
    """Verify "value <= limit" ("upper") or "value >= limit" ("lower") with a probability.

    A sample fails when it violates the limit (value > limit, resp. value < limit). The
    requirement is met when the Clopper-Pearson lower bound on the success probability,
    at ``confidence``, is >= ``probability``.

    Samples excluded by ``mask`` are NOT counted, neither as trials nor as failures. A
    flight that failed (crashed, diverged) fails the requirement too: count it by passing
    it with a violating value (e.g. +inf for an upper limit) and no mask, or by giving the
    number of such flights as ``extra_failures``, which adds to both n and failures.

    Args:
        values: (n,) per-run values; +-inf allowed, NaN not among included samples.
        limit: the requirement's limit, same unit as values.
        side: "upper" (value <= limit) or "lower" (value >= limit).
        probability: success probability required, in (0, 1) (default 3 sigma, 0.99865).
        confidence: in (0, 1) (default 0.9).
        mask: optional (n,) boolean, True = sample counts.
        extra_failures: failed runs not in ``values``, >= 0.

    Returns:
        dict(n, failures, success_lower_bound, probability, confidence, met, samples_needed),
        samples_needed = required_samples(probability, confidence, failures): the run count
        that would show the requirement with the failures seen so far.
    """
    side = _side(side)
    x = _included(values, mask, allow_inf=True)
    if np.ndim(limit) != 0 or math.isnan(float(limit)):
        raise ValueError(f"limit must be a number (not NaN), got {limit!r}")
    p = _open_unit(probability, "probability")
    c = _open_unit(confidence, "confidence")
    extra = _count(extra_failures, "extra_failures", 0)
    violated = x > float(limit) if side == "upper" else x < float(limit)
    n = int(x.size) + extra
    failures = int(np.count_nonzero(violated)) + extra
    if n == 0:
        raise ValueError("requirement_check needs at least one sample or extra failure, got 0")
    bound = success_lower_bound(n, failures, c)
    return {
        "n": n,
        "failures": failures,
        "success_lower_bound": bound,
        "probability": p,
        "confidence": c,
        "met": bool(bound >= p),
        "samples_needed": required_samples(p, c, failures),
    }


def failure_rate(ok_mask: ArrayLike) -> dict:
    """Observed failure rate and its one-sided 90 % Clopper-Pearson upper bound.

    upper_bound_90 is the q_U with P[Binomial(n, q_U) <= failures] = 0.1, the 0.9 quantile of
    Beta(failures + 1, n - failures) (1 - 0.1^(1/n) with no failures; 1 if all failed).

    Args:
        ok_mask: (n,) boolean, True = the run succeeded; n >= 1.

    Returns:
        dict(n, failures, rate, upper_bound_90).

    >>> r = failure_rate([True] * 22)
    >>> r["failures"], round(r["upper_bound_90"], 4)
    (0, 0.0994)
    """
    from scipy import stats

    ok = np.asarray(ok_mask)
    if ok.dtype != np.bool_ or ok.ndim != 1 or ok.size == 0:
        raise ValueError(
            f"ok_mask must be a non-empty 1-D boolean array, got dtype {ok.dtype} shape {ok.shape}"
        )
    n = int(ok.size)
    failures = n - int(np.count_nonzero(ok))
    upper = 1.0 if failures == n else float(stats.beta.ppf(0.9, failures + 1, n - failures))
    return {"n": n, "failures": failures, "rate": failures / n, "upper_bound_90": upper}
