"""Sensitivities of flight outcomes to dispersed numbers, and linear covariance analysis.

For a Monte Carlo campaign (`MonteCarlo`: a nominal model and a `DispersionSet`) the
outcomes y (any per-sample summary column: cut-off altitude, max q-bar, impact point, ...)
are a function y = f(x) of the draws x. Linearised at the draws' means x0,

    y ~ f(x0) + J (x - x0),    J = df/dx (one forward-mode pass, `jax.jacfwd`),
    Cov(y) ~ J Cov(x) J^T,

with Cov(x) from the distributions' variances and the correlations of the set. A correlation
is between the draws' underlying normals (a Gaussian copula); the covariance of two draws is
E[(x_a - m_a)(x_b - m_b)] over that bivariate normal, by Gauss-Hermite quadrature: rho sigma_a
sigma_b for two normal draws, less for others (a normal and a lognormal of sigma 1 correlate
at rho / sqrt(e - 1) = 0.76 rho). One
forward-mode Jacobian of n_x columns replaces a Monte Carlo run when the dispersions are small
enough for the outcomes to respond linearly; `compare_with_montecarlo` says how well it does.

Occurrence draws (events that happen or not) have no derivative and are not supported here:
leave them out of the set used for linear analysis.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from launchjax.dispersions import DispersionError, Occurrence

__all__ = ["Linearization", "linearize", "compare_with_montecarlo"]


class Linearization(eqx.Module):
    """Outcomes, Jacobian and covariances of a linearised campaign.

    Attributes:
        outcomes: names of the outcomes (rows of `jacobian`).
        inputs: names of the draws (columns), ``name`` or ``name[j]`` for per-element ones.
        nominal: outcome values at the draws' means, (n_y,).
        jacobian: d outcome / d draw, (n_y, n_x), in the outcomes' and draws' units.
        input_covariance: Cov(x), (n_x, n_x).
        covariance: J Cov(x) J^T, (n_y, n_y).
    """

    outcomes: tuple[str, ...] = eqx.field(static=True)
    inputs: tuple[str, ...] = eqx.field(static=True)
    nominal: jax.Array
    jacobian: jax.Array
    input_covariance: jax.Array
    covariance: jax.Array

    @property
    def std(self) -> jax.Array:
        """Linear standard deviations of the outcomes."""
        return jnp.sqrt(jnp.diag(self.covariance))

    def contributions(self) -> dict[str, np.ndarray]:
        """outcome -> variance contributed by each input alone (J_ij^2 Var(x_j)), (n_x,)."""
        var_x = np.diag(np.asarray(self.input_covariance))
        jac = np.asarray(self.jacobian)
        return {name: jac[i] ** 2 * var_x for i, name in enumerate(self.outcomes)}


def _layout(mc):
    """[(name, shape)] of the draws, the flat names, means and covariance of x."""
    spec = mc.dispersions
    shapes, names, means, variances = [], [], [], []
    for d in spec.dispersions:
        if isinstance(d.distribution, Occurrence):
            raise DispersionError(
                f"dispersion {d.name!r}: an occurrence has no derivative; linearise a set "
                "without it"
            )
        shape = spec._targets[d.name][0].shape if d.per_element else ()
        size = int(np.prod(shape)) if shape else 1
        mean, var = d.distribution.moments()
        shapes.append((d.name, shape))
        names += [d.name] if not shape else [f"{d.name}[{j}]" for j in range(size)]
        means += [mean] * size
        variances += [var] * size
    cov = np.diag(variances)
    index = {n: i for i, n in enumerate(names)}
    by_name = {d.name: d.distribution for d in spec.dispersions}
    for c in spec.correlations:
        m = np.asarray(c.matrix, dtype=float)
        for a, na in enumerate(c.names):
            for b, nb in enumerate(c.names):
                i, j = index[na], index[nb]
                if i != j:
                    cov[i, j] = _copula_covariance(by_name[na], by_name[nb], m[a, b])
    return shapes, names, np.asarray(means), cov


def _copula_covariance(dist_a, dist_b, rho: float, n: int = 64) -> float:
    """Cov(x_a, x_b) of x = T(z) for standard normals z_a, z_b of correlation rho: a
    tensor Gauss-Hermite rule (exact to round-off for smooth transforms: 64 x 64 nodes)."""
    z, w = np.polynomial.hermite_e.hermegauss(n)
    w = w / w.sum()
    z_a, u = z[:, None], z[None, :]
    z_b = rho * z_a + np.sqrt(max(1.0 - rho * rho, 0.0)) * u
    x_a = np.asarray(dist_a.transform(jnp.asarray(np.broadcast_to(z_a, z_b.shape)), None))
    x_b = np.asarray(dist_b.transform(jnp.asarray(z_b), None))
    ww = w[:, None] * w[None, :]
    m_a, m_b = np.sum(ww * x_a), np.sum(ww * x_b)
    return float(np.sum(ww * (x_a - m_a) * (x_b - m_b)))


def linearize(mc, outcomes) -> Linearization:
    """Linearise the campaign `mc` at the draws' means (see the module docstring).

    Args:
        mc: a `MonteCarlo` (its nominal model, dispersions, flight options).
        outcomes: summary column names (see `montecarlo.flight_summary`).
    """
    outcomes = tuple(outcomes)
    mc.dispersions._require_checked(mc.model)
    shapes, names, x0, cov = _layout(mc)

    def unflatten(x):
        draws, k = {}, 0
        for name, shape in shapes:
            size = int(np.prod(shape)) if shape else 1
            draws[name] = x[k] if not shape else x[k : k + size].reshape(shape)
            k += size
        return draws

    def f(model, x):
        dispersed = mc.dispersions.apply(model, unflatten(x))
        summary, _ = mc.fly(dispersed, adjoint=diffrax.ForwardMode())
        missing = [o for o in outcomes if o not in summary]
        if missing:
            raise ValueError(f"unknown outcomes {missing}; known: {', '.join(sorted(summary))}")
        return jnp.stack([summary[o] for o in outcomes])

    @eqx.filter_jit
    def value_and_jacobian(model, x):
        return f(model, x), jax.jacfwd(lambda x: f(model, x))(x)

    y0, jac = value_and_jacobian(mc.model, jnp.asarray(x0))
    cov = jnp.asarray(cov)
    return Linearization(
        outcomes=outcomes,
        inputs=tuple(names),
        nominal=y0,
        jacobian=jac,
        input_covariance=cov,
        covariance=jac @ cov @ jac.T,
    )


def compare_with_montecarlo(lin: Linearization, table, ok=None) -> dict:
    """Linear vs sample standard deviations and correlations of the outcomes.

    Returns dict: outcome -> {linear_std, sample_std, ratio, std_error (of the sample std,
    normal theory)} and the two correlation matrices.
    """
    ok = np.ones(len(table), bool) if ok is None else np.asarray(ok)
    y = np.column_stack([table[o].to_numpy() for o in lin.outcomes])[ok]
    y = y[np.all(np.isfinite(y), axis=1)]
    n = len(y)
    sample_cov = np.cov(y.T, ddof=1).reshape(len(lin.outcomes), len(lin.outcomes))
    lin_std = np.asarray(lin.std)
    out = {}
    for i, name in enumerate(lin.outcomes):
        s = float(np.sqrt(sample_cov[i, i]))
        out[name] = {
            "linear_std": float(lin_std[i]),
            "sample_std": s,
            "ratio": float(lin_std[i] / s) if s > 0 else float("nan"),
            "std_error": s / np.sqrt(2 * (n - 1)),
        }

    def corr(c):
        d = np.sqrt(np.diag(c))
        return c / np.outer(d, d)

    return {
        "n": n,
        "outcomes": out,
        "linear_correlation": corr(np.asarray(lin.covariance)).tolist(),
        "sample_correlation": corr(sample_cov).tolist(),
    }
