"""Tests of launchjax.stats against closed forms and independent references.

References:
- Zero-failure success bound p_L = (1 - c)^(1/n) and sample sizes n = ceil(ln(1 - c) / ln p):
  1705 runs for 99.865 % at 90 % confidence and 767 for 99.7 % / 90 % (Hanson & Beard,
  NASA/TP-2010-216447, 2010).
- Classical one-sided 95 % / 95 % nonparametric tolerance sample sizes: 59 runs with the
  largest value as bound, 93 with the second largest, 124 with the third, 153 with the
  fourth (Wilks 1941; the "59-sample rule").
- Exact binomial tails from scipy.stats.binom (a different code path from the Beta
  quantiles that the module uses), scanned over n by brute force.
- 2-D Gaussian content of the Mahalanobis contour k: chi-square(2).cdf(k^2), scipy.stats.chi2.
"""

import dataclasses
import doctest
import math

import numpy as np
import pytest
from scipy import stats as sps

import launchjax.stats as lstats
from launchjax.stats import (
    Ellipse,
    covariance_ellipse,
    describe,
    dispersion_ellipse,
    failure_rate,
    order_statistic_bound,
    required_samples,
    requirement_check,
    success_lower_bound,
    summarize_columns,
)


def brute_force_required_samples(p, c, failures, n_max=20_000):
    """Smallest n with P[Binomial(n, 1 - p) <= failures] <= 1 - c, by scanning n."""
    n = np.arange(max(failures, 1), n_max)
    ok = sps.binom.cdf(failures, n, 1.0 - p) <= 1.0 - c
    return int(n[np.argmax(ok)])


def rotation(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def mahalanobis_sq(points, center, cov):
    d = points - center
    return np.einsum("...i,ij,...j->...", d, np.linalg.inv(cov), d)


def test_docstring_examples():
    result = doctest.testmod(lstats)
    assert result.attempted > 0 and result.failed == 0


# --- binomial bounds and sample sizes -----------------------------------------------------


@pytest.mark.parametrize("p, c, n", [(0.99865, 0.9, 1705), (0.997, 0.9, 767), (0.95, 0.95, 59)])
def test_required_samples_zero_failures(p, c, n):
    assert required_samples(p, c) == n
    assert p**n <= 1.0 - c < p ** (n - 1)  # n shows it, n - 1 does not
    assert success_lower_bound(n, 0, c) >= p > success_lower_bound(n - 1, 0, c)


@pytest.mark.parametrize("failures, n", [(0, 59), (1, 93), (2, 124), (3, 153)])
def test_required_samples_wilks_95_95(failures, n):
    assert required_samples(0.95, 0.95, failures) == n


@pytest.mark.parametrize("p, c", [(0.99, 0.9), (0.99865, 0.9), (0.9, 0.95), (0.5, 0.99)])
@pytest.mark.parametrize("failures", [1, 2, 5])
def test_required_samples_matches_binomial_scan(p, c, failures):
    assert required_samples(p, c, failures) == brute_force_required_samples(p, c, failures)


@pytest.mark.parametrize("n", [1, 10, 59, 1705, 100_000])
@pytest.mark.parametrize("c", [0.5, 0.9, 0.95, 0.999])
def test_success_lower_bound_zero_failures_closed_form(n, c):
    assert success_lower_bound(n, 0, c) == pytest.approx((1.0 - c) ** (1.0 / n), rel=1e-14)


@pytest.mark.parametrize("n, failures", [(10, 1), (100, 3), (1705, 1), (5000, 40), (20, 19)])
@pytest.mark.parametrize("c", [0.9, 0.95])
def test_success_lower_bound_is_the_binomial_tail_root(n, failures, c):
    p_l = success_lower_bound(n, failures, c)
    assert 0.0 < p_l < 1.0 - failures / n  # below the point estimate
    assert sps.binom.cdf(failures, n, 1.0 - p_l) == pytest.approx(1.0 - c, rel=1e-9)


def test_success_lower_bound_all_failed_is_zero():
    assert success_lower_bound(7, 7, 0.9) == 0.0


@pytest.mark.parametrize(
    "args, match",
    [
        ((0, 0, 0.9), "n must be an integer >= 1, got 0"),
        ((-5, 0, 0.9), "n must be an integer >= 1"),
        ((10.0, 0, 0.9), "n must be an integer"),
        ((10, -1, 0.9), "failures must be an integer >= 0"),
        ((10, 11, 0.9), "failures must be <= n = 10, got 11"),
        ((10, 0, 1.2), r"confidence must be in \(0, 1\), got 1.2"),
        ((10, 0, 0.0), r"confidence must be in \(0, 1\)"),
        ((10, 0, float("nan")), r"confidence must be in \(0, 1\)"),
    ],
)
def test_success_lower_bound_rejects_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        success_lower_bound(*args)


@pytest.mark.parametrize(
    "args, match",
    [
        ((1.2, 0.9), r"probability must be in \(0, 1\), got 1.2"),
        ((1.0, 0.9), r"probability must be in \(0, 1\)"),
        ((0.99, -0.1), r"confidence must be in \(0, 1\)"),
        ((0.99, 0.9, -1), "failures must be an integer >= 0"),
        ((0.99, 0.9, True), "failures must be an integer"),
    ],
)
def test_required_samples_rejects_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        required_samples(*args)


# --- order statistics ---------------------------------------------------------------------


def test_order_statistic_bound_59_sample_rule():
    assert 1 - 0.95**59 >= 0.95 > 1 - 0.95**58
    x = np.random.default_rng(1).normal(size=59)
    up = order_statistic_bound(x, 0.95, 0.95)
    assert (up["value"], up["order"], up["n"], up["side"], up["met"]) == (
        x.max(),
        59,
        59,
        "upper",
        True,
    )
    low = order_statistic_bound(x, 0.95, 0.95, side="lower")
    assert (low["value"], low["order"]) == (x.min(), 1)
    with pytest.raises(ValueError, match="needs at least 59 included samples.*got 58"):
        order_statistic_bound(x[:58], 0.95, 0.95)


def test_order_statistic_bound_second_largest_at_93():
    x = np.random.default_rng(2).normal(size=93)
    b = order_statistic_bound(x, 0.95, 0.95)
    assert b["order"] == 92 and b["value"] == np.sort(x)[-2]


@pytest.mark.parametrize("p, c", [(0.95, 0.95), (0.99865, 0.9), (0.9, 0.5)])
def test_order_statistic_bound_needs_required_samples(p, c):
    n = required_samples(p, c)
    x = np.arange(float(n))
    assert order_statistic_bound(x, p, c)["order"] == n
    with pytest.raises(ValueError, match=f"needs at least {n} included samples"):
        order_statistic_bound(x[:-1], p, c)


def test_order_statistic_bound_respects_mask():
    x = np.r_[np.arange(59.0), 1e6, np.nan]
    mask = np.r_[np.ones(59, bool), False, False]
    assert order_statistic_bound(x, 0.95, 0.95, mask=mask)["value"] == 58.0


@pytest.mark.parametrize("side", ["upper", "lower"])
def test_order_statistic_bound_coverage_by_simulation(side):
    n, p, c, trials = 100, 0.9, 0.9, 4000
    data = np.random.default_rng(3).normal(size=(trials, n))
    q_true = sps.norm.ppf(p) if side == "upper" else sps.norm.ppf(1.0 - p)
    results = [order_statistic_bound(row, p, c, side=side) for row in data]
    bounds = np.array([r["value"] for r in results])
    covered = bounds >= q_true if side == "upper" else bounds <= q_true
    m = results[0]["order"] if side == "upper" else n + 1 - results[0]["order"]
    exact = sps.binom.cdf(m - 1, n, p)  # the order statistic's exact coverage
    assert exact >= c > sps.binom.cdf(m - 2, n, p)  # m is the smallest that qualifies
    se = math.sqrt(c * (1.0 - c) / trials)
    assert covered.mean() >= c - 3.0 * se
    assert covered.mean() == pytest.approx(exact, abs=3.0 * se)


def test_order_statistic_bound_rejects_bad_input():
    x = np.arange(100.0)
    with pytest.raises(ValueError, match="side must be 'upper' or 'lower'"):
        order_statistic_bound(x, 0.9, 0.9, side="both")
    with pytest.raises(ValueError, match=r"probability must be in \(0, 1\), got 1.2"):
        order_statistic_bound(x, 1.2, 0.9)
    with pytest.raises(ValueError, match="values holds 1 NaN among its 100 included samples"):
        order_statistic_bound(np.r_[x[:-1], np.nan], 0.9, 0.9)
    with pytest.raises(ValueError, match=r"mask shape \(99,\) does not match values shape \(100,"):
        order_statistic_bound(x, 0.9, 0.9, mask=np.ones(99, bool))


# --- requirement checks and failure rates -------------------------------------------------


def test_requirement_check_1705_clean_runs_meet_3_sigma_at_90():
    x = np.random.default_rng(4).uniform(0.0, 1.0, size=1705)
    r = requirement_check(x, limit=1.0)
    assert (r["n"], r["failures"], r["met"], r["samples_needed"]) == (1705, 0, True, 1705)
    assert r["success_lower_bound"] == pytest.approx(0.1 ** (1 / 1705), rel=1e-14)
    assert (r["probability"], r["confidence"]) == (0.99865, 0.9)
    short = requirement_check(x[:1704], limit=1.0)
    assert (short["met"], short["samples_needed"]) == (False, 1705)


def test_requirement_check_counts_violations_and_extra_failures():
    x = np.r_[np.zeros(1704), 2.0]
    r = requirement_check(x, limit=1.0)
    assert (r["n"], r["failures"], r["met"]) == (1705, 1, False)
    assert r["samples_needed"] == brute_force_required_samples(0.99865, 0.9, 1)
    assert sps.binom.cdf(1, 1705, 1 - r["success_lower_bound"]) == pytest.approx(0.1, rel=1e-9)
    extra = requirement_check(np.zeros(1704), limit=1.0, extra_failures=1)
    assert {k: extra[k] for k in ("n", "failures", "met")} == {
        "n": 1705,
        "failures": 1,
        "met": False,
    }
    lower = requirement_check(-x, limit=-1.0, side="lower")
    assert (lower["n"], lower["failures"]) == (1705, 1)


def test_requirement_check_masked_samples_are_not_counted():
    x = np.r_[np.zeros(1705), 5.0, np.nan]
    mask = np.r_[np.ones(1705, bool), False, False]
    r = requirement_check(x, limit=1.0, mask=mask)
    assert (r["n"], r["failures"], r["met"]) == (1705, 0, True)
    assert requirement_check(np.r_[np.zeros(1705), np.inf], 1.0)["failures"] == 1


def test_requirement_check_rejects_bad_input():
    with pytest.raises(ValueError, match="extra_failures must be an integer >= 0"):
        requirement_check(np.zeros(10), 1.0, extra_failures=-1)
    with pytest.raises(ValueError, match="limit must be a number"):
        requirement_check(np.zeros(10), float("nan"))
    with pytest.raises(ValueError, match=r"confidence must be in \(0, 1\)"):
        requirement_check(np.zeros(10), 1.0, confidence=1.0)
    with pytest.raises(ValueError, match="mask must be boolean"):
        requirement_check(np.zeros(10), 1.0, mask=np.ones(10, int))


def test_failure_rate_against_closed_form_and_binomial_tail():
    r = failure_rate(np.ones(100, bool))
    assert (r["n"], r["failures"], r["rate"]) == (100, 0, 0.0)
    assert r["upper_bound_90"] == pytest.approx(1.0 - 0.1 ** (1 / 100), rel=1e-12)
    ok = np.ones(200, bool)
    ok[[3, 50, 99]] = False
    r = failure_rate(ok)
    assert (r["failures"], r["rate"]) == (3, 0.015)
    assert sps.binom.cdf(3, 200, r["upper_bound_90"]) == pytest.approx(0.1, rel=1e-9)
    assert failure_rate(np.zeros(5, bool))["upper_bound_90"] == 1.0
    with pytest.raises(ValueError, match="ok_mask must be a non-empty 1-D boolean array"):
        failure_rate(np.ones(5))


# --- ellipses -----------------------------------------------------------------------------


def test_covariance_ellipse_diagonal():
    e = covariance_ellipse(np.diag([4.0, 1.0]))
    np.testing.assert_allclose(e.semi_axes, [6.0, 3.0], rtol=1e-15)
    np.testing.assert_array_equal(e.center, [0.0, 0.0])
    assert e.angle_rad == 0.0 and e.n_sigma == 3.0
    assert e.probability == pytest.approx(1.0 - math.exp(-4.5), rel=1e-15)
    assert e.probability == pytest.approx(sps.chi2.cdf(9.0, 2), rel=1e-12)
    tall = covariance_ellipse(np.diag([1.0, 4.0]), n_sigma=1.0)
    np.testing.assert_allclose(tall.semi_axes, [2.0, 1.0], rtol=1e-15)
    assert tall.angle_rad == pytest.approx(math.pi / 2)  # the closed end of (-pi/2, pi/2]
    assert covariance_ellipse(np.eye(2)).angle_rad == 0.0  # a circle


@pytest.mark.parametrize("theta", [-1.4, -0.6, 0.0, 0.3, 1.2, 1.5707])
def test_covariance_ellipse_recovers_rotation(theta):
    r = rotation(theta)
    cov = r @ np.diag([9.0, 0.25]) @ r.T
    e = covariance_ellipse(cov, center=(10.0, -3.0), n_sigma=2.0)
    np.testing.assert_allclose(e.semi_axes, [6.0, 1.0], rtol=1e-12)
    assert e.angle_rad == pytest.approx(theta, abs=1e-12)
    flipped = covariance_ellipse(
        rotation(theta + math.pi) @ np.diag([9.0, 0.25]) @ rotation(-theta - math.pi)
    )
    assert flipped.angle_rad == pytest.approx(theta, abs=1e-12)  # axis direction, mod pi


def test_covariance_ellipse_probability_sets_scale():
    e = covariance_ellipse(np.diag([4.0, 1.0]), probability=0.5)
    k = math.sqrt(2.0 * math.log(2.0))
    assert e.n_sigma == pytest.approx(k, rel=1e-15) and e.probability == 0.5
    assert sps.chi2.cdf(e.n_sigma**2, 2) == pytest.approx(0.5, rel=1e-12)
    np.testing.assert_allclose(e.semi_axes, [2.0 * k, k], rtol=1e-15)


def test_ellipse_points_lie_on_the_mahalanobis_contour():
    r = rotation(0.7)
    cov = r @ np.diag([5.0, 0.8]) @ r.T
    center = np.array([3.0, 4.0])
    e = covariance_ellipse(cov, center=center, n_sigma=2.5, n_points=50)
    pts = e.points()
    assert pts.shape == (50, 2) and e.points(7).shape == (7, 2)
    np.testing.assert_allclose(pts[0], pts[-1], atol=1e-12)
    np.testing.assert_allclose(mahalanobis_sq(pts, center, cov), 2.5**2, rtol=1e-12)
    assert e.contains(pts).all()
    assert e.contains(center + 0.99 * (pts - center)).all()
    assert not e.contains(center + 1.01 * (pts - center)).any()
    assert e.contains(center).shape == () and e.contains(center)


def test_degenerate_ellipse_of_a_singular_covariance():
    e = covariance_ellipse([[1.0, 1.0], [1.0, 1.0]], n_sigma=1.0)
    np.testing.assert_allclose(e.semi_axes, [math.sqrt(2.0), 0.0], atol=1e-15)
    assert e.angle_rad == pytest.approx(math.pi / 4)
    assert e.contains([[0.5, 0.5], [0.0, 0.0]]).all()
    assert not e.contains([[0.5, 0.4], [1.0, 1.0]]).any()


def test_ellipse_is_immutable():
    e = covariance_ellipse(np.eye(2))
    with pytest.raises(dataclasses.FrozenInstanceError):
        e.n_sigma = 2.0
    with pytest.raises(ValueError, match="read-only"):
        e.semi_axes[0] = 1.0
    assert isinstance(e, Ellipse)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            dict(cov=[[1.0, 2.0], [2.0, 1.0]]),
            "positive semi-definite, its smallest eigenvalue is -1",
        ),
        (dict(cov=[[-1.0, 0.0], [0.0, 1.0]]), "smallest eigenvalue is -1"),
        (dict(cov=[[1.0, 0.5], [0.0, 1.0]]), "cov must be symmetric"),
        (dict(cov=np.eye(3)), r"cov must be a finite \(2, 2\) array"),
        (dict(cov=[[np.nan, 0.0], [0.0, 1.0]]), r"cov must be a finite \(2, 2\) array"),
        (dict(cov=np.eye(2), n_sigma=2.0, probability=0.5), "n_sigma or probability, not both"),
        (dict(cov=np.eye(2), probability=1.2), r"probability must be in \(0, 1\), got 1.2"),
        (dict(cov=np.eye(2), n_sigma=-1.0), "n_sigma must be finite and > 0"),
        (dict(cov=np.eye(2), n_points=2), "n_points must be an integer >= 3"),
    ],
)
def test_covariance_ellipse_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        covariance_ellipse(**kwargs)


@pytest.mark.parametrize("n_sigma, probability", [(3.0, None), (None, 0.5)])
def test_dispersion_ellipse_contains_the_gaussian_fraction(n_sigma, probability):
    n = 200_000
    rng = np.random.default_rng(5)
    r = rotation(0.4)
    cov = r @ np.diag([400.0, 25.0]) @ r.T
    xy = rng.multivariate_normal([1000.0, -200.0], cov, size=n)
    junk = np.full((5, 2), np.nan)  # failed runs, masked out
    x, y = np.r_[xy[:, 0], junk[:, 0]], np.r_[xy[:, 1], junk[:, 1]]
    mask = np.r_[np.ones(n, bool), np.zeros(5, bool)]
    e = dispersion_ellipse(x, y, mask=mask, n_sigma=n_sigma, probability=probability)
    np.testing.assert_allclose(e.center, [1000.0, -200.0], atol=0.2)  # 4 standard errors
    assert e.angle_rad == pytest.approx(0.4, abs=0.01)
    expected = 1.0 - math.exp(-0.5 * e.n_sigma**2)
    se = math.sqrt(expected * (1.0 - expected) / n)
    fresh = rng.multivariate_normal([1000.0, -200.0], cov, size=n)
    for sample in (xy, fresh):
        assert e.contains(sample).mean() == pytest.approx(expected, abs=4.0 * se)


def test_dispersion_ellipse_rejects_bad_input():
    with pytest.raises(ValueError, match="at least 3 included samples, got 2"):
        dispersion_ellipse([0.0, 1.0], [1.0, 0.0])
    with pytest.raises(ValueError, match="x and y must have the same shape"):
        dispersion_ellipse(np.zeros(5), np.zeros(4))
    with pytest.raises(ValueError, match="y holds 2 NaN among its 5 included samples"):
        dispersion_ellipse(np.arange(5.0), [0.0, np.nan, 2.0, np.nan, 1.0])


# --- summaries ----------------------------------------------------------------------------


def test_describe_against_numpy():
    x = np.random.default_rng(6).normal(3.0, 2.0, size=1000)
    d = describe(x)
    keys = ["n", "mean", "std", "min", "max", "p0.135", "p1", "p5", "p50", "p95", "p99", "p99.865"]
    assert list(d) == keys
    assert d["n"] == 1000
    assert d["mean"] == pytest.approx(np.mean(x), rel=1e-14)
    assert d["std"] == pytest.approx(np.sqrt(np.sum((x - x.mean()) ** 2) / 999), rel=1e-12)
    assert (d["min"], d["max"]) == (x.min(), x.max())
    for q in (0.135, 1, 5, 50, 95, 99, 99.865):
        assert d[f"p{q:g}"] == pytest.approx(np.percentile(x, q), rel=1e-14)
    assert d["p50"] == pytest.approx(np.median(x), rel=1e-14)


def test_describe_mask_and_custom_percentiles():
    x = np.array([5.0, np.nan, 1.0, 3.0, 1e9])
    d = describe(x, mask=[True, False, True, True, False], percentiles=[0, 25, 100])
    assert d == {
        "n": 3,
        "mean": 3.0,
        "std": 2.0,
        "min": 1.0,
        "max": 5.0,
        "p0": 1.0,
        "p25": 2.0,
        "p100": 5.0,
    }
    assert math.isnan(describe([7.0])["std"])


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        (([1.0, np.nan, np.nan],), {}, "values holds 2 NaN among its 3 included samples"),
        (([1.0, np.inf],), {}, "values holds 1 infinite values"),
        (([1.0, 2.0],), dict(mask=[True]), r"mask shape \(1,\) does not match values shape \(2,\)"),
        (([1.0, 2.0],), dict(mask=[False, False]), "no included samples"),
        ((np.ones((2, 2)),), {}, "values must be a 1-D array"),
        ((["a", "b"],), {}, "values must hold real numbers"),
        (([1.0, 2.0],), dict(percentiles=[50, 101]), r"percentiles must be .* in \[0, 100\]"),
        (([1.0, 2.0],), dict(percentiles=[-1]), r"percentiles must be"),
    ],
)
def test_describe_rejects_bad_input(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        describe(*args, **kwargs)


def test_summarize_columns_skips_non_numeric_and_applies_mask():
    ok = np.array([True, True, False, True])
    table = {
        "run": np.arange(4),
        "name": np.array(["a", "b", "c", "d"]),
        "ok": ok,
        "apogee_m": np.array([1.0e5, 1.2e5, np.nan, 1.1e5]),
        "impact_xy_m": np.zeros((4, 2)),
    }
    s = summarize_columns(table, mask=ok)
    assert list(s) == ["run", "apogee_m"]
    assert s["apogee_m"] == describe(table["apogee_m"], mask=ok)
    assert s["run"]["mean"] == pytest.approx(np.mean([0, 1, 3]))
    assert list(summarize_columns(table, mask=ok, columns=["apogee_m"])) == ["apogee_m"]
    with pytest.raises(ValueError, match="column 'apogee_m': values holds 1 NaN"):
        summarize_columns(table)
    with pytest.raises(ValueError, match=r"columns not in table: \['mass'\]"):
        summarize_columns(table, columns=["mass"])
    with pytest.raises(ValueError, match=r"must be 1-D integer or float.*\['name'\]"):
        summarize_columns(table, columns=["name"])
    with pytest.raises(ValueError, match="table must be a mapping"):
        summarize_columns([1.0, 2.0])
