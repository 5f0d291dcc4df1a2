"""Linear covariance analysis against Monte Carlo and finite differences.

A small ballistic body with small dispersions (drag coefficient, mass, launch velocity,
correlated): the forward-mode Jacobian of the impact time and range matches central finite
differences of the same flight, and the linear standard deviations and correlation match a
600-sample Monte Carlo run of the same dispersions within its sampling error.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
from test_montecarlo import _model

from launchjax.dispersions import (
    Correlation,
    Dispersion,
    DispersionError,
    DispersionSet,
    Normal,
    Occurrence,
    Uniform,
)
from launchjax.montecarlo import MonteCarlo
from launchjax.sensitivity import compare_with_montecarlo, linearize

OUTCOMES = ("event.ground_impact_s", "impact_downrange_m", "cutoff_speed_earth_m_s")
SPEC = DispersionSet(
    [
        Dispersion("cd", "vehicle.aero.cd", Normal(0.02), mode="relative"),
        Dispersion("mass", "y0.m", Uniform(-0.2, 0.2)),
        Dispersion("v_up", "y0.v_i[2]", Normal(0.5)),
        Dispersion("v", "y0.v_i", Normal(0.3), per_element=True),
    ],
    [Correlation(("cd", "v_up"), ((1.0, 0.5), (0.5, 1.0)))],
)


@pytest.fixture(scope="module")
def campaign():
    mc = MonteCarlo(_model(), SPEC, t1=60.0, ts=np.linspace(0, 60, 61), seed=11, max_steps=512)
    return mc, linearize(mc, OUTCOMES)


def test_jacobian_matches_central_differences(campaign):
    mc, lin = campaign
    assert lin.inputs == ("cd", "mass", "v_up", "v[0]", "v[1]", "v[2]")
    x0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    names = ("cd", "mass", "v_up", "v")

    @eqx.filter_jit
    def fly(model, x):
        draws = dict(zip(names[:3], x[:3])) | {"v": x[3:]}
        summary, _ = mc.fly(SPEC.apply(model, draws))
        return jnp.stack([summary[o] for o in OUTCOMES])

    def f(x):
        return np.asarray(fly(mc.model, jnp.asarray(x)))

    np.testing.assert_allclose(np.asarray(lin.nominal), f(x0), rtol=1e-12)
    jac = np.asarray(lin.jacobian)
    for j, h in enumerate((1e-3, 1e-2, 1e-2, 1e-2, 1e-2, 1e-2)):
        e = np.zeros(6)
        e[j] = h
        fd = (f(x0 + e) - f(x0 - e)) / (2 * h)
        np.testing.assert_allclose(jac[:, j], fd, rtol=1e-5, atol=1e-9, err_msg=lin.inputs[j])


def test_linear_covariance_matches_montecarlo(campaign):
    mc, lin = campaign
    result = mc.run(600, chunk=300, progress=False)
    assert result.ok.all()
    cmp = compare_with_montecarlo(lin, result.table, result.ok)
    for name, c in cmp["outcomes"].items():
        # Within 4 standard errors of the sample standard deviation.
        assert abs(c["linear_std"] - c["sample_std"]) < 4 * c["std_error"], (name, c)
    lin_r = np.asarray(cmp["linear_correlation"])
    mc_r = np.asarray(cmp["sample_correlation"])
    # Correlation: standard error (1 - r^2) / sqrt(n).
    se = (1 - lin_r**2) / np.sqrt(cmp["n"]) + 1e-12
    assert np.all(np.abs(lin_r - mc_r) <= 4 * se + 1e-9)
    contributions = lin.contributions()["event.ground_impact_s"]
    assert contributions.sum() == pytest.approx(float(lin.covariance[0, 0]), rel=0.5)


def test_occurrence_draws_cannot_be_linearised():
    spec = DispersionSet([Dispersion("out", "vehicle.aero.cd", Occurrence(0.1, 0, 1))])
    mc = MonteCarlo(_model(), spec, t1=10.0, ts=[0.0, 10.0])
    with pytest.raises(DispersionError, match="occurrence has no derivative"):
        linearize(mc, ["t_final_s"])


def test_input_covariance_of_correlated_non_normal_draws():
    # Correlations are between the draws' underlying normals; the covariance of the draws
    # themselves follows from the transforms (before: rho sigma_a sigma_b for any pair).
    from launchjax.dispersions import LogNormal
    from launchjax.sensitivity import _layout

    rho, s_log = 0.8, 1.0
    spec = DispersionSet(
        [
            Dispersion("v_up", "y0.v_i[2]", Normal(0.5)),
            Dispersion("cd", "vehicle.aero.cd", LogNormal(s_log), mode="factor"),
            Dispersion("mass", "y0.m", Uniform(-0.2, 0.2)),
        ],
        [Correlation(("v_up", "cd", "mass"), ((1, rho, rho), (rho, 1, rho), (rho, rho, 1)))],
    )
    mc = MonteCarlo(_model(), spec, t1=10.0, ts=[0.0, 10.0])
    spec.check(mc.model)
    _, names, _, cov = _layout(mc)
    i, j, k = names.index("v_up"), names.index("cd"), names.index("mass")
    # Closed forms: Cov(s z_a, exp(s_log z_b)) = s rho s_log exp(s_log^2 / 2);
    # Cov(s z_a, lo + (hi - lo) Phi(z_b)) = s rho (hi - lo) E[phi(z)], E[phi(z)] = 1 / (2 sqrt(pi)).
    assert cov[i, j] == pytest.approx(0.5 * rho * s_log * np.exp(s_log**2 / 2), rel=1e-10)
    assert cov[i, k] == pytest.approx(0.5 * rho * 0.4 / (2 * np.sqrt(np.pi)), rel=1e-10)
    # And the lognormal-uniform pair against 400 000 draws of the copula.
    rng = np.random.default_rng(0)
    z = rng.standard_normal((400_000, 2))
    z_b = z[:, 0]
    z_c = rho * z[:, 0] + np.sqrt(1 - rho**2) * z[:, 1]
    from scipy.special import ndtr

    x_b, x_c = np.exp(s_log * z_b), -0.2 + 0.4 * ndtr(z_c)
    sample = np.cov(x_b, x_c)[0, 1]
    assert cov[j, k] == pytest.approx(sample, rel=0.02)
    assert cov[j, k] == pytest.approx(cov[k, j], rel=1e-12)
