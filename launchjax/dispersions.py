"""Declarative dispersions: which model numbers vary in a Monte Carlo run, and how.

A `Dispersion` names one or more PyTree leaves of a `FlightModel` by path
(``"vehicle.stages[0].engine.mass_flow"``, ``"env.wind.direction_from"``,
``"vehicle.stages[0].massprops.cg_full[1]"``: fields by name, tuple items and array elements
by ``[i]``), a distribution, and how the draw x changes the nominal value v:

    absolute  v + x           relative  v (1 + x)
    factor    v x             replace   x

A draw is one number applied to every element of the leaf (a table-wide scale or shift)
unless ``per_element=True`` (an independent draw per element). Each distribution is a
transform of a standard normal z (and, for `Occurrence`, an independent uniform u), so
correlated groups (`Correlation`) are a Gaussian copula: the z of the members are mixed by a
square root of the correlation matrix, then each member keeps its own marginal distribution.

Sampling is a pure function of (seed, global sample index): the key of sample i is
``fold_in(PRNGKey(seed), i)`` and each entry draws from ``fold_in(that key, crc32(name))``.
Results therefore do not depend on chunk size, worker count or order; a run extended from N
to 2N samples keeps its first N; adding an entry to a set leaves the other entries' draws as
they were (common random numbers across spec changes).

Every spec is checked before anything runs (`DispersionSet.check`): unknown paths, leaves
that are not float arrays, negative sigmas, empty ranges, correlation matrices that are not
symmetric, unit-diagonal and positive semi-definite are rejected with the entry named.
"""

from __future__ import annotations

import dataclasses
import re
import zlib
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.special import ndtr, ndtri

__all__ = [
    "Normal",
    "TruncatedNormal",
    "Uniform",
    "LogNormal",
    "Occurrence",
    "Dispersion",
    "Correlation",
    "DispersionSet",
    "DispersionError",
    "MODES",
]

MODES = ("absolute", "relative", "factor", "replace")
"""How a draw x changes the nominal value v: v + x, v (1 + x), v x, x."""


class DispersionError(ValueError):
    """A dispersion spec that cannot be applied; the message names the entry."""


def _finite(where: str, **values) -> None:
    for name, v in values.items():
        if not np.isfinite(v):
            raise DispersionError(f"{where}: {name} = {v} must be finite")


# --- distributions (each a transform of a standard normal z, and a uniform u) ------------


@dataclasses.dataclass(frozen=True)
class Normal:
    """x = mean + sigma z."""

    sigma: float
    mean: float = 0.0

    def check(self, where: str) -> None:
        _finite(where, sigma=self.sigma, mean=self.mean)
        if self.sigma < 0:
            raise DispersionError(f"{where}: sigma = {self.sigma} must be >= 0")

    def transform(self, z, u):
        return self.mean + self.sigma * z

    def moments(self) -> tuple[float, float]:
        """(mean, variance) of x."""
        return self.mean, self.sigma**2


@dataclasses.dataclass(frozen=True)
class TruncatedNormal:
    """A normal (mean, sigma) restricted to [lo, hi], by inverse CDF (no rejection)."""

    sigma: float
    lo: float
    hi: float
    mean: float = 0.0

    def check(self, where: str) -> None:
        _finite(where, sigma=self.sigma, mean=self.mean, lo=self.lo, hi=self.hi)
        if not self.sigma > 0:
            raise DispersionError(f"{where}: sigma = {self.sigma} must be > 0")
        if not self.lo < self.hi:
            raise DispersionError(f"{where}: lo = {self.lo} must be < hi = {self.hi}")
        if self.hi < self.mean - 8 * self.sigma or self.lo > self.mean + 8 * self.sigma:
            raise DispersionError(
                f"{where}: [lo, hi] = [{self.lo}, {self.hi}] lies more than 8 sigma from the mean"
            )

    def transform(self, z, u):
        alpha = (self.lo - self.mean) / self.sigma
        beta = (self.hi - self.mean) / self.sigma
        # The inverse CDF is taken in the tail nearer the mean's other side, where Phi is
        # small and keeps its precision: for an interval in the upper tail (alpha + beta > 0)
        # the mirror image [-beta, -alpha] is sampled with Phi(-z) and negated, so the draw
        # still increases with z (correlations keep their sign). Directly, Phi(alpha) and
        # Phi(beta) round to 1 beyond ~6 sigma, and p to exactly 1: a draw at hi (measured:
        # 11 of 200 000 draws of [7, 20] sigma at 20, and 8 distinct values in [7.9, 8]).
        if alpha + beta > 0:
            alpha, beta, z, sign = -beta, -alpha, -z, -1.0
        else:
            sign = 1.0
        a, b = ndtr(alpha), ndtr(beta)
        x = self.mean + sign * self.sigma * ndtri(a + ndtr(z) * (b - a))
        return jnp.clip(x, self.lo, self.hi)

    def moments(self) -> tuple[float, float]:
        from scipy.stats import truncnorm

        a, b = (self.lo - self.mean) / self.sigma, (self.hi - self.mean) / self.sigma
        m, v = truncnorm.stats(a, b, loc=self.mean, scale=self.sigma, moments="mv")
        return float(m), float(v)


@dataclasses.dataclass(frozen=True)
class Uniform:
    """x uniform on [lo, hi] (x = lo + (hi - lo) Phi(z))."""

    lo: float
    hi: float

    def check(self, where: str) -> None:
        _finite(where, lo=self.lo, hi=self.hi)
        if not self.lo <= self.hi:
            raise DispersionError(f"{where}: lo = {self.lo} must be <= hi = {self.hi}")

    def transform(self, z, u):
        return self.lo + (self.hi - self.lo) * ndtr(z)

    def moments(self) -> tuple[float, float]:
        return 0.5 * (self.lo + self.hi), (self.hi - self.lo) ** 2 / 12.0


@dataclasses.dataclass(frozen=True)
class LogNormal:
    """x = median exp(sigma z): a positive factor (use with mode "factor")."""

    sigma: float
    median: float = 1.0

    def check(self, where: str) -> None:
        _finite(where, sigma=self.sigma, median=self.median)
        if self.sigma < 0:
            raise DispersionError(f"{where}: sigma = {self.sigma} must be >= 0")
        if not self.median > 0:
            raise DispersionError(f"{where}: median = {self.median} must be > 0")

    def transform(self, z, u):
        return self.median * jnp.exp(self.sigma * z)

    def moments(self) -> tuple[float, float]:
        s2 = self.sigma**2
        return self.median * np.exp(s2 / 2), self.median**2 * (np.exp(s2) - 1) * np.exp(s2)


@dataclasses.dataclass(frozen=True)
class Occurrence:
    """With `probability`, x uniform on [lo, hi]; otherwise x = `otherwise` (default +inf).

    For failures that happen or not, e.g. an engine out at a uniformly drawn time:
    ``Dispersion("engine_out", "vehicle.stages[0].engine_out_time", Occurrence(0.01, 0, 162),
    mode="replace")``.

    The event happens where the draw's normal z is low (Phi(z) < probability). In a
    correlation group that makes a positive correlation mean "less likely to happen when the
    partner is high", and, with the default otherwise = +inf, the value rises with z either
    way; the time within [lo, hi] is an independent uniform.
    """

    probability: float
    lo: float
    hi: float
    otherwise: float = float("inf")

    def check(self, where: str) -> None:
        _finite(where, probability=self.probability, lo=self.lo, hi=self.hi)
        if not 0.0 <= self.probability <= 1.0:
            raise DispersionError(f"{where}: probability = {self.probability} must be in [0, 1]")
        if not self.lo <= self.hi:
            raise DispersionError(f"{where}: lo = {self.lo} must be <= hi = {self.hi}")

    def transform(self, z, u):
        happens = ndtr(z) < self.probability
        return jnp.where(happens, self.lo + (self.hi - self.lo) * u, self.otherwise)


DISTRIBUTIONS = {
    "normal": Normal,
    "truncated_normal": TruncatedNormal,
    "uniform": Uniform,
    "lognormal": LogNormal,
    "occurrence": Occurrence,
}
"""Distribution names accepted in TOML dispersion tables."""


# --- paths -----------------------------------------------------------------------------

_TOKEN = re.compile(r"\s*(?:\.?([A-Za-z_]\w*)|\[\s*(-?\d+(?:\s*,\s*-?\d+)*)\s*\])")


def parse_path(path: str) -> list[str | tuple[int, ...]]:
    """``"a.b[0].c[1, 2]"`` -> ``["a", "b", (0,), "c", (1, 2)]``."""
    tokens, pos = [], 0
    while pos < len(path):
        m = _TOKEN.match(path, pos)
        if not m or m.end() == pos:
            raise DispersionError(f"path {path!r}: cannot parse at {path[pos:]!r}")
        name, index = m.groups()
        tokens.append(name if name else tuple(int(i) for i in index.split(",")))
        pos = m.end()
    if not tokens or not isinstance(tokens[0], str):
        raise DispersionError(f"path {path!r} must start with a field name")
    return tokens


@dataclasses.dataclass(frozen=True)
class _Target:
    """A resolved path: how to reach the leaf, and which elements of it (None: all)."""

    getter: object  # callable(model) -> leaf
    elements: tuple[int, ...] | None
    shape: tuple[int, ...]  # shape of the dispersed part


def _fields(obj) -> list[str]:
    if dataclasses.is_dataclass(obj):
        return [f.name for f in dataclasses.fields(obj) if not f.metadata.get("static", False)]
    return []


def _static(obj) -> list[str]:
    return [f.name for f in dataclasses.fields(obj) if f.metadata.get("static", False)]


def resolve(model, path: str, where: str) -> _Target:
    """Check that `path` names a float leaf of `model`; a getter for `eqx.tree_at`."""
    tokens = parse_path(path)
    steps: list = []
    obj, shown = model, type(model).__name__
    elements = None
    for k, tok in enumerate(tokens):
        if elements is not None:
            raise DispersionError(f"{where}: path {path!r}: nothing may follow an element index")
        if isinstance(tok, str):
            if not dataclasses.is_dataclass(obj) or tok not in _fields(obj) + _static(obj):
                raise DispersionError(
                    f"{where}: path {path!r}: {shown} ({type(obj).__name__}) has no field "
                    f"{tok!r}; fields: {', '.join(_fields(obj)) or 'none'}"
                )
            field = {f.name: f for f in dataclasses.fields(obj)}.get(tok)
            if field is not None and field.metadata.get("static", False):
                raise DispersionError(
                    f"{where}: path {path!r}: {shown}.{tok} is a static (structural) field and "
                    "cannot be dispersed"
                )
            obj = getattr(obj, tok)
            shown = f"{shown}.{tok}"
            steps.append(tok)
        elif isinstance(obj, tuple | list):
            if len(tok) != 1 or not -len(obj) <= tok[0] < len(obj):
                raise DispersionError(
                    f"{where}: path {path!r}: {shown} has {len(obj)} items, index {list(tok)}"
                )
            obj = obj[tok[0]]
            shown = f"{shown}[{tok[0]}]"
            steps.append(tok[0])
        elif isinstance(obj, jax.Array | np.ndarray):
            shape = np.shape(obj)
            if len(tok) != len(shape) or not all(-n <= i < n for i, n in zip(tok, shape)):
                raise DispersionError(
                    f"{where}: path {path!r}: {shown} has shape {shape}, index {list(tok)}"
                )
            elements = tok
        else:
            raise DispersionError(
                f"{where}: path {path!r}: {shown} ({type(obj).__name__}) cannot be indexed"
            )
        del k
    if not isinstance(obj, jax.Array | np.ndarray | float) or not jnp.issubdtype(
        jnp.asarray(obj).dtype, jnp.floating
    ):
        raise DispersionError(
            f"{where}: path {path!r}: {shown} is a {type(obj).__name__}, not a float array"
        )

    def getter(m, steps=tuple(steps)):
        for s in steps:
            m = getattr(m, s) if isinstance(s, str) else m[s]
        return m

    shape = () if elements is not None else tuple(np.shape(obj))
    return _Target(getter, elements, shape)


# --- specs ----------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Dispersion:
    """One dispersed quantity: a name, the leaf path(s), a distribution, a mode.

    Args:
        name: unique name (the column of its draw in the results, `disp.<name>`).
        path: leaf path, or a tuple of paths that all get the same draw (e.g. the CG offset
            of both the full and the empty stack).
        distribution: `Normal`, `TruncatedNormal`, `Uniform`, `LogNormal` or `Occurrence`.
        mode: one of `MODES` (default "absolute").
        per_element: independent draws for each element of the leaf (default one draw).
        description: free text (units, source of the number).
    """

    name: str
    path: str | tuple[str, ...]
    distribution: Normal | TruncatedNormal | Uniform | LogNormal | Occurrence
    mode: str = "absolute"
    per_element: bool = False
    description: str = ""

    @property
    def paths(self) -> tuple[str, ...]:
        return (self.path,) if isinstance(self.path, str) else tuple(self.path)


@dataclasses.dataclass(frozen=True)
class Correlation:
    """Correlation (of the underlying normals) between named scalar dispersions."""

    names: tuple[str, ...]
    matrix: tuple[tuple[float, ...], ...]


class DispersionSet:
    """A checked set of dispersions (and correlations) for one model structure.

    `sample(model, seed, index)` is pure and traceable: vmap it over indices.
    """

    def __init__(self, dispersions: Sequence[Dispersion], correlations=()):
        self.dispersions = tuple(dispersions)
        self.correlations = tuple(correlations)
        self._targets: dict[str, list[_Target]] | None = None
        self._checked_for = None

    # -- validation --

    def check(self, model) -> DispersionSet:
        """Validate every entry against `model`; raises `DispersionError` naming the entry."""
        names = [d.name for d in self.dispersions]
        targets = {}
        for k, d in enumerate(self.dispersions):
            where = f"dispersions[{k}] {d.name!r}"
            if not isinstance(d, Dispersion):
                raise DispersionError(f"dispersions[{k}] must be a Dispersion, got {d!r}")
            if not d.name or names.count(d.name) > 1:
                raise DispersionError(f"{where}: names must be unique and non-empty")
            if not hasattr(d.distribution, "transform"):
                raise DispersionError(f"{where}: unknown distribution {d.distribution!r}")
            d.distribution.check(where)
            if d.mode not in MODES:
                raise DispersionError(f"{where}: mode {d.mode!r} is not one of {MODES}")
            if isinstance(d.distribution, LogNormal) and d.mode not in ("factor", "replace"):
                raise DispersionError(
                    f"{where}: a lognormal draw is a positive factor: use mode 'factor' "
                    f"(or 'replace'), not {d.mode!r}"
                )
            if not d.paths:
                raise DispersionError(f"{where}: no path given")
            ts = [resolve(model, p, where) for p in d.paths]
            if d.per_element and len({t.shape for t in ts}) > 1:
                raise DispersionError(
                    f"{where}: per-element draws need leaves of one shape, got "
                    f"{[t.shape for t in ts]}"
                )
            targets[d.name] = ts
        for g, c in enumerate(self.correlations):
            where = f"correlations[{g}] {list(c.names)}"
            unknown = [n for n in c.names if n not in names]
            if unknown:
                raise DispersionError(f"{where}: unknown dispersion names {unknown}")
            if len(set(c.names)) != len(c.names):
                raise DispersionError(f"{where}: a name appears twice")
            for n in c.names:
                d = self.dispersions[names.index(n)]
                if d.per_element:
                    raise DispersionError(f"{where}: {n!r} is per-element; correlate scalars")
            _check_correlation(where, c.matrix, len(c.names))
        grouped = [n for c in self.correlations for n in c.names]
        if len(set(grouped)) != len(grouped):
            raise DispersionError("correlations: a dispersion belongs to two groups")
        self._targets = targets
        self._checked_for = jax.tree.structure(model)
        return self

    def __getstate__(self):
        # The resolved targets hold closures, which do not pickle (a `MonteCarlo.run`
        # worker gets the set pickled): they are resolved again on first use.
        return self.__dict__ | {"_targets": None, "_checked_for": None}

    def _require_checked(self, model):
        if self._targets is None or jax.tree.structure(model) != self._checked_for:
            self.check(model)

    # -- sampling --

    def draws(self, model, seed, index) -> dict[str, jax.Array]:
        """name -> draw (scalar, or the leaf's shape when per-element) for sample `index`."""
        self._require_checked(model)
        key = jax.random.fold_in(jax.random.PRNGKey(seed), index)
        z, u = {}, {}
        for d in self.dispersions:
            shape = self._targets[d.name][0].shape if d.per_element else ()
            k = jax.random.fold_in(key, zlib.crc32(d.name.encode()))
            kz, ku = jax.random.split(k)
            z[d.name] = jax.random.normal(kz, shape, dtype=float)
            u[d.name] = jax.random.uniform(ku, shape, dtype=float)
        for c in self.correlations:
            root = _sqrt_psd(np.asarray(c.matrix, dtype=float))
            mixed = jnp.asarray(root) @ jnp.stack([z[n] for n in c.names])
            for i, n in enumerate(c.names):
                z[n] = mixed[i]
        return {d.name: d.distribution.transform(z[d.name], u[d.name]) for d in self.dispersions}

    def apply(self, model, draws: dict):
        """The model with every dispersion applied (pure; traceable)."""
        self._require_checked(model)
        for d in self.dispersions:
            x = draws[d.name]
            for t in self._targets[d.name]:
                model = eqx.tree_at(
                    t.getter, model, replace_fn=lambda v, t=t, x=x, d=d: _changed(v, t, x, d.mode)
                )
        return model

    def sample(self, model, seed, index):
        """(dispersed model, draws) of sample `index` (see the module docstring)."""
        draws = self.draws(model, seed, index)
        return self.apply(model, draws), draws

    def describe(self) -> list[dict]:
        """The spec as JSON-ready dicts (for manifests and reports)."""
        out = []
        for d in self.dispersions:
            out.append(
                {
                    "name": d.name,
                    "path": list(d.paths),
                    "distribution": type(d.distribution).__name__,
                    "parameters": dataclasses.asdict(d.distribution),
                    "mode": d.mode,
                    "per_element": d.per_element,
                    "description": d.description,
                }
            )
        corr = [
            {"names": list(c.names), "matrix": np.asarray(c.matrix).tolist()}
            for c in self.correlations
        ]
        return out + ([{"correlations": corr}] if corr else [])


def _changed(v, target: _Target, x, mode: str):
    v = jnp.asarray(v, dtype=float)
    part = v if target.elements is None else v[target.elements]
    new = {
        "absolute": lambda: part + x,
        "relative": lambda: part * (1.0 + x),
        "factor": lambda: part * x,
        "replace": lambda: jnp.broadcast_to(jnp.asarray(x, dtype=part.dtype), jnp.shape(part)),
    }[mode]()
    return new if target.elements is None else v.at[target.elements].set(new)


def _check_correlation(where: str, matrix, n: int) -> None:
    c = np.asarray(matrix, dtype=float)
    if c.shape != (n, n):
        raise DispersionError(f"{where}: matrix must be {n} x {n}, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise DispersionError(f"{where}: matrix has non-finite entries")
    if not np.allclose(c, c.T, atol=1e-12):
        raise DispersionError(f"{where}: matrix is not symmetric")
    if not np.allclose(np.diag(c), 1.0, atol=1e-12):
        raise DispersionError(f"{where}: diagonal must be 1, got {np.diag(c).tolist()}")
    if np.any(np.abs(c) > 1.0 + 1e-12):
        raise DispersionError(f"{where}: entries must lie in [-1, 1]")
    smallest = float(np.linalg.eigvalsh(c).min())
    if smallest < -1e-10:
        raise DispersionError(
            f"{where}: matrix is not positive semi-definite (smallest eigenvalue {smallest:.3g})"
        )


def _sqrt_psd(c: np.ndarray) -> np.ndarray:
    """A square root R with R R^T = c for a PSD matrix (eigen-decomposition, so singular
    matrices such as perfect correlation are allowed)."""
    w, v = np.linalg.eigh(c)
    return v * np.sqrt(np.clip(w, 0.0, None))
