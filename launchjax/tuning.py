"""Gradient-based tuning of model parameters through the 6DOF flight, with optax.

A tuning problem is a `MonteCarlo` campaign (the nominal model, how a flight is flown and
summarised, and optionally its dispersions), the tunable parameters (`Parameter`: a leaf path
of the `FlightModel`, as for dispersions, with a reparametrisation for bounds), and a loss
made of terms on the per-flight summary and time histories:

    Target(outcome, target, scale)        ((y - target) / scale)^2
    Limit(outcome, limit, scale, side)    softplus((y - limit) / scale)^2 (one-sided)
    Minimize(outcome, scale)              y / scale  (e.g. propellant used, final mass < 0)
    PathMax(channel, scale, sharpness)    (smooth max of the channel along the flight / scale)^2
    PathIntegral(channel, scale)          mean over the flight of (channel / scale)^2
    Track(channel, reference, scale)      mean over the flight of ((channel - reference) / scale)^2

Every term is dimensionless: `scale` carries the outcome's unit (documented with each
column in `montecarlo.flight_summary`; channels in `Trajectory.channels`). Terms over the
nominal flight, or robust ones over a batch of dispersed flights (`aggregate` = "mean",
"mean_std" (mean + k std) or "cvar" (mean of the worst ceil(alpha n) of the n samples)).

`Tuner.run` minimises with any optax optimiser (default Adam with an exponentially decaying
learning rate), records loss, gradient norm, parameters and seconds per step, and stops with
an error naming the step and the parameter when the loss or a gradient is not finite.
Gradients are reverse mode by default, through the flight's accepted steps replayed
backwards from their saved stages (`launchjax.ReplayAdjoint`: the same gradient as diffrax's
checkpointed adjoint, to round-off, at ~3.4-4.0 x a flight on the built-in problem against
diffrax's 4.7-4.9 x), or forward
mode (`adjoint="forward"`: its cost grows with the number of parameters, reverse mode's
does not; on the built-in Falcon 9 problem it costs 12.2 against reverse mode's 9.6 ms at
4, and compiles faster), or diffrax's checkpointed adjoint (`adjoint="checkpointed"`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from launchjax.dispersions import resolve
from launchjax.numerics import safe_sqrt
from launchjax.simulate import ReplayAdjoint

__all__ = [
    "Parameter",
    "Target",
    "Limit",
    "Minimize",
    "PathMax",
    "PathIntegral",
    "Track",
    "Tuner",
    "TuningError",
    "apply_parameters",
    "save_parameters",
    "load_parameters",
]


ADJOINTS = ("reverse", "checkpointed", "forward")
"""How `Tuner` differentiates the flight (see `Tuner`)."""


class TuningError(FloatingPointError):
    """A non-finite loss or gradient; the message names the step and the parameter."""


# --- parameters -----------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A tunable scalar leaf (``path`` into the `FlightModel`) and its reparametrisation.

    The optimiser sees an unconstrained u (0 at the start value v0):
      transform "linear":   v = v0 + scale u            (scale: the parameter's typical change)
      transform "positive": v = v0 exp(u)               (stays > 0)
      transform "bounded":  v = lo + (hi - lo) sigmoid(u + logit((v0 - lo) / (hi - lo)))
    """

    path: str
    transform: str = "linear"
    scale: float = 1.0
    lo: float | None = None
    hi: float | None = None

    def check(self, model, where: str):
        """(start value, resolved target) of the parameter in `model`; raises if unusable."""
        target = resolve(model, self.path, where)
        if target.shape not in ((), (1,)) and target.elements is None:
            raise ValueError(f"{where}: {self.path!r} is not a scalar (shape {target.shape})")
        v0 = float(np.asarray(_get(model, target)))
        if self.transform not in ("linear", "positive", "bounded"):
            raise ValueError(
                f"{where}: transform {self.transform!r} is not linear/positive/bounded"
            )
        if self.transform == "linear" and not (math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"{where}: scale = {self.scale} must be > 0")
        if self.transform == "positive" and not v0 > 0:
            raise ValueError(f"{where}: a positive parameter must start > 0, got {v0}")
        if self.transform == "bounded":
            if self.lo is None or self.hi is None or not self.lo < v0 < self.hi:
                raise ValueError(
                    f"{where}: bounded needs lo < start < hi, got lo={self.lo}, start={v0}, "
                    f"hi={self.hi}"
                )
        return v0, target

    def value(self, u, v0):
        if self.transform == "linear":
            return v0 + self.scale * u
        if self.transform == "positive":
            return v0 * jnp.exp(u)
        s0 = (v0 - self.lo) / (self.hi - self.lo)
        return self.lo + (self.hi - self.lo) * jax.nn.sigmoid(u + math.log(s0 / (1 - s0)))


def _get(model, target):
    leaf = target.getter(model)
    return leaf if target.elements is None else leaf[target.elements]


# --- loss terms -------------------------------------------------------------------------


def _outcome(summary, term):
    """The summary column a term names; a misspelt one is an error naming the term and the
    columns there are (raised as the loss is traced, before any flight runs)."""
    if term.outcome not in summary:
        raise ValueError(
            f"{type(term).__name__}({term.outcome!r}): no such outcome; the flight summary's "
            f"columns are {', '.join(sorted(summary))}"
        )
    return summary[term.outcome]


@dataclasses.dataclass(frozen=True)
class Target:
    """((outcome - target) / scale)^2 x weight."""

    outcome: str
    target: float
    scale: float
    weight: float = 1.0

    def __call__(self, summary, hist):
        return self.weight * ((_outcome(summary, self) - self.target) / self.scale) ** 2


@dataclasses.dataclass(frozen=True)
class Limit:
    """One-sided penalty: softplus((outcome - limit) / scale)^2 x weight (side "upper"), or
    the mirror image for side "lower"; ~0 well inside the limit, quadratic beyond it."""

    outcome: str
    limit: float
    scale: float
    side: str = "upper"
    weight: float = 1.0

    def __call__(self, summary, hist):
        excess = (_outcome(summary, self) - self.limit) / self.scale
        excess = excess if self.side == "upper" else -excess
        return self.weight * jax.nn.softplus(excess) ** 2


@dataclasses.dataclass(frozen=True)
class Minimize:
    """outcome / scale x weight (negative weight maximises)."""

    outcome: str
    scale: float
    weight: float = 1.0

    def __call__(self, summary, hist):
        return self.weight * _outcome(summary, self) / self.scale


def _valid(hist, channel):
    x = hist[channel]
    ok = jnp.isfinite(x)
    return jnp.where(ok, x, 0.0), ok


@dataclasses.dataclass(frozen=True)
class PathMax:
    """(smooth max of a channel over the flight / scale)^2 x weight; the smooth max is
    log-sum-exp with `sharpness` (>= the true max, by at most log(n) / sharpness)."""

    channel: str
    scale: float
    sharpness: float = 20.0
    weight: float = 1.0

    def __call__(self, summary, hist):
        x, ok = _valid(hist, self.channel)
        z = jnp.where(ok, self.sharpness * x / self.scale, -jnp.inf)
        return self.weight * (jax.scipy.special.logsumexp(z) / self.sharpness) ** 2


@dataclasses.dataclass(frozen=True)
class PathIntegral:
    """Mean over the valid output times of (channel / scale)^2, x weight (e.g. control
    effort with the gimbal angle)."""

    channel: str
    scale: float
    weight: float = 1.0

    def __call__(self, summary, hist):
        x, ok = _valid(hist, self.channel)
        return (
            self.weight
            * jnp.sum(jnp.where(ok, (x / self.scale) ** 2, 0.0))
            / jnp.maximum(jnp.sum(ok), 1)
        )


@dataclasses.dataclass(frozen=True)
class Track:
    """Mean over the output times of ((channel - reference) / scale)^2, x weight: follow a
    reference history (a designed trajectory, or the flight of a known-good law), given at
    the campaign's output times (`reference` of the same length as `ts`; NaN where there is
    none). Times where the flight or the reference has no value are left out."""

    channel: str
    reference: tuple[float, ...]
    scale: float
    weight: float = 1.0

    def __post_init__(self):
        ref = np.asarray(self.reference, dtype=float)
        if ref.ndim != 1 or ref.size == 0:
            raise ValueError(f"Track({self.channel!r}): reference must be a 1-D sequence")
        object.__setattr__(self, "reference", tuple(float(r) for r in ref))

    def __call__(self, summary, hist):
        x, ok = _valid(hist, self.channel)
        ref = jnp.asarray(self.reference)
        ok = ok & jnp.isfinite(ref)
        err = jnp.where(ok, (x - jnp.where(ok, ref, 0.0)) / self.scale, 0.0)
        return self.weight * jnp.sum(err**2) / jnp.maximum(jnp.sum(ok), 1)


def cvar_count(alpha: float, n: int) -> int:
    """How many of n samples CVaR at level alpha averages: ceil(alpha n), at least 1."""
    return max(1, math.ceil(alpha * n - 1e-9))


def aggregate_losses(losses, aggregate: str, k: float = 1.0, alpha: float = 0.1) -> jax.Array:
    """A robust batch's loss from its samples' losses (n,): "mean", "mean_std" (mean + k std)
    or "cvar" (the mean of the worst `cvar_count(alpha, n)`).

    Failed samples (NaN loss) are left out: the statistics are of the samples that flew; if
    none did (for CVaR: fewer than its count), the loss is NaN (and `Tuner.run` stops). Their
    derivatives are masked by the where on the loss (a failed flight's own derivatives are
    finite: `simulate`).
    """
    ok = jnp.isfinite(losses)
    n_ok = jnp.sum(ok)
    safe = jnp.where(ok, losses, 0.0)
    mean = jnp.where(n_ok > 0, jnp.sum(safe) / jnp.maximum(n_ok, 1), jnp.nan)
    if aggregate == "mean":
        return mean
    if aggregate == "mean_std":
        var = jnp.sum(jnp.where(ok, (safe - mean) ** 2, 0.0)) / jnp.maximum(n_ok, 1)
        # The spread's derivative at zero spread (every sample alike, e.g. a dispersion no
        # sample of the batch drew) is 0, not sqrt's infinity times 0.
        return mean + k * safe_sqrt(var)
    worst = cvar_count(alpha, losses.shape[0])
    tail = jax.lax.top_k(jnp.where(ok, losses, -jnp.inf), worst)[0]
    return jnp.where(n_ok >= worst, jnp.mean(jnp.where(jnp.isfinite(tail), tail, 0.0)), jnp.nan)


# --- the tuner --------------------------------------------------------------------------


class Tuner:
    """Minimise a loss over parameters of a campaign's model (see the module docstring).

    Args:
        mc: the `MonteCarlo` campaign (its history_channels must hold the channels of the
            path terms).
        params: the `Parameter`s.
        terms: the loss terms (summed).
        samples: None for the nominal flight; or a number of dispersed samples per step
            (robust tuning, sample indices `resample` per step or fixed).
        aggregate: "mean", "mean_std" (mean + k std) or "cvar" (mean of the worst ceil(alpha n) of
            the n samples).
        adjoint: "reverse" (`launchjax.ReplayAdjoint`: the accepted steps transposed from
            their saved stages, which take max_steps x (stages + 2) x states x 8 bytes per
            segment of each flight; default), "checkpointed" (diffrax's checkpointed adjoint,
            a checkpoint per step: the same gradient, slower, with a state's worth of
            memory per step) or "forward" (jacfwd through diffrax's `ForwardMode`).
    """

    def __init__(
        self,
        mc,
        params: Sequence[Parameter],
        terms: Sequence,
        *,
        samples: int | None = None,
        aggregate: str = "mean",
        k: float = 1.0,
        alpha: float = 0.1,
        resample: bool = False,
        adjoint: str = "reverse",
    ):
        if adjoint not in ADJOINTS:
            raise ValueError(f"adjoint must be one of {ADJOINTS}, got {adjoint!r}")
        if aggregate not in ("mean", "mean_std", "cvar"):
            raise ValueError(f"aggregate must be mean, mean_std or cvar, got {aggregate!r}")
        if samples is not None and (not isinstance(samples, int) or samples < 2):
            raise ValueError(f"samples must be an integer >= 2 (or None), got {samples!r}")
        if not 0 < alpha <= 1:
            raise ValueError(f"alpha must be in (0, 1], got {alpha}")
        if not terms:
            raise ValueError("terms must not be empty")
        self.mc, self.params, self.terms = mc, tuple(params), tuple(terms)
        checked = [p.check(mc.model, f"params[{i}]") for i, p in enumerate(self.params)]
        self.v0 = [v0 for v0, _ in checked]
        self._targets = [target for _, target in checked]
        for t in self.terms:
            channel = getattr(t, "channel", None)
            if channel is not None and channel not in mc.history_channels:
                raise ValueError(
                    f"{type(t).__name__}({channel!r}) needs {channel!r} in the campaign's "
                    "history_channels"
                )
            if isinstance(t, Track) and len(t.reference) != len(mc.ts):
                raise ValueError(
                    f"Track({channel!r}): reference has {len(t.reference)} values, the "
                    f"campaign's output times {len(mc.ts)}"
                )
        self.samples, self.aggregate, self.k, self.alpha = samples, aggregate, k, alpha
        self.resample, self.adjoint = resample, adjoint
        self._grad = eqx.filter_jit(self._value_and_grad)
        self._loss = eqx.filter_jit(self._loss_fn)
        self._values = jax.jit(self._value_vector)  # one dispatch per step, not one per op

    def model_at(self, u, model=None):
        """The model with the parameters at the unconstrained values u."""
        model = self.mc.model if model is None else model
        for p, t, v0, ui in zip(self.params, self._targets, self.v0, u):
            model = _set(model, t, p.value(ui, v0))
        return model

    def values(self, u) -> dict[str, float]:
        """path -> parameter value at u."""
        vector = np.asarray(self._values(jnp.asarray(u, dtype=float)))
        return {p.path: float(v) for p, v in zip(self.params, vector)}

    def _value_vector(self, u):
        return jnp.stack([p.value(ui, v0) for p, v0, ui in zip(self.params, self.v0, u)])

    def _flight_loss(self, model):
        if self.adjoint == "forward":
            adjoint = diffrax.ForwardMode()
        elif self.adjoint == "checkpointed":  # no recomputation in the backward pass
            adjoint = diffrax.RecursiveCheckpointAdjoint(checkpoints=self.mc.max_steps)
        else:  # the accepted steps, replayed backwards from their saved stages
            adjoint = ReplayAdjoint()
        summary, hist = self.mc.fly(model, adjoint=adjoint)
        loss = sum(t(summary, hist) for t in self.terms)
        # A flight the campaign counts as failed (max_steps, lost control, over a limit, a
        # launch vehicle's ground impact) has finite outcomes from wherever it stopped; they
        # are not the flight's. Its loss is NaN, as an undefined outcome's (`run` stops on
        # it; a robust batch leaves the sample out: `_loss_fn`).
        return jnp.where(summary["status"] == 0, loss, jnp.nan)

    def _loss_fn(self, u, indices):
        model = self.model_at(u)
        if self.samples is None:
            return self._flight_loss(model)
        spec = self.mc.dispersions

        def one(i):
            return self._flight_loss(spec.sample(model, self.mc.seed, i)[0])

        losses = self.mc.over_samples(one, indices)  # the campaign's batching
        return aggregate_losses(losses, self.aggregate, self.k, self.alpha)

    def _value_and_grad(self, u, indices):
        if self.adjoint == "forward":
            # The loss comes out of the same pass as its tangents (jacfwd's aux): a separate
            # call would fly the flight once more (XLA does not merge the two solves).
            def loss_twice(u):
                value = self._loss_fn(u, indices)
                return value, value

            grad, value = jax.jacfwd(loss_twice, has_aux=True)(u)
            return value, grad
        return jax.value_and_grad(self._loss_fn)(u, indices)

    def _indices(self, step):
        n = 1 if self.samples is None else self.samples
        start = step * n if self.resample else 0
        return jnp.arange(start, start + n, dtype=jnp.uint32)

    def loss(self, u=None, step: int = 0) -> float:
        u = jnp.zeros(len(self.params)) if u is None else jnp.asarray(u, dtype=float)
        return float(self._loss(u, self._indices(step)))

    def value_and_grad(self, u=None, step: int = 0):
        """(loss, d loss / d u) at u (default the start)."""
        u = jnp.zeros(len(self.params)) if u is None else jnp.asarray(u, dtype=float)
        return self._grad(u, self._indices(step))

    def run(self, steps: int = 100, optimizer=None, progress: bool = True) -> dict:
        """Minimise for `steps` optimiser steps; returns the history and the tuned values.

        Returns dict: values (path -> tuned value), u (unconstrained), loss, initial_loss,
        history (list of dicts: step, loss, grad_norm, values, seconds), model (the tuned
        FlightModel). The tuned values are those of the lowest loss met (the last iterate
        with `resample`, whose losses are of different batches). In a robust batch, failed
        samples (status not ok) are left out of the aggregate; a failed nominal flight, or
        a batch of which none flew, stops the run (`TuningError`).
        """
        if not isinstance(steps, int) or steps < 1:
            raise ValueError(f"steps must be a positive integer, got {steps!r}")
        if optimizer is None:
            optimizer = optax.adam(optax.exponential_decay(0.1, steps, 0.1))
        u = jnp.zeros(len(self.params))
        state = optimizer.init(u)

        @jax.jit  # one program per run: the optimiser's many small operations, dispatched once
        def update(grad, state, u):
            updates, state = optimizer.update(grad, state, u)
            return optax.apply_updates(u, updates), state

        history = []
        best = (np.inf, u)
        for step in range(steps):
            start = time.perf_counter()
            try:
                value, grad = self._grad(u, self._indices(step))
                value, grad = float(value), np.asarray(grad)
            except RuntimeError as err:  # a NaN met a checked solve (e.g. an event's adjoint)
                value = float(self._loss(u, self._indices(step)))
                if math.isfinite(value):
                    raise TuningError(
                        f"step {step}: the gradient w.r.t. {[p.path for p in self.params]} is "
                        f"not finite at {self.values(u)} ({str(err).splitlines()[0]})"
                    ) from err
                grad = np.full(len(self.params), np.nan)
            seconds = time.perf_counter() - start
            if not math.isfinite(value):
                raise TuningError(
                    f"step {step}: the loss is {value} at {self.values(u)}; a flight failed or "
                    "an outcome is undefined (e.g. an impact point of an orbit)"
                )
            bad = [p.path for p, g in zip(self.params, grad) if not np.isfinite(g)]
            if bad:
                raise TuningError(f"step {step}: the gradient w.r.t. {bad} is not finite")
            history.append(
                {
                    "step": step,
                    "loss": value,
                    "grad_norm": float(np.linalg.norm(grad)),
                    "values": self.values(u),
                    "seconds": seconds,
                }
            )
            if value < best[0] and not self.resample:
                best = (value, u)
            if progress:
                print(f"tune step {step:4d}  loss {value:.6g}  |grad| {np.linalg.norm(grad):.3g}")
            u, state = update(jnp.asarray(grad), state, u)
        final = float(self._grad(u, self._indices(steps))[0])  # the compiled program
        # With a batch drawn afresh each step, losses of different steps are of different
        # batches: the smallest is the luckiest batch, not the best parameters. The result
        # is then the last iterate, with its loss on the next batch.
        if final < best[0] or self.resample:
            best = (final, u)
        return {
            "values": self.values(best[1]),
            "u": np.asarray(best[1]),
            "loss": best[0],
            "initial_loss": history[0]["loss"],
            "history": history,
            "model": self.model_at(best[1]),
        }


# --- tuned-parameter files --------------------------------------------------------------

PARAMS_FORMAT = "launchjax-parameters/1"


def _set(model, target, value):
    """The model with the leaf (or element) of a resolved path set to a scalar value."""
    return eqx.tree_at(
        target.getter,
        model,
        replace_fn=lambda leaf: (
            jnp.broadcast_to(value, jnp.shape(leaf)).astype(float)
            if target.elements is None
            else jnp.asarray(leaf, float).at[target.elements].set(value)
        ),
    )


def apply_parameters(model, values: dict):
    """The `FlightModel` with each path set to its value (scalars; see `Parameter`)."""
    for k, (path, value) in enumerate(values.items()):
        target = resolve(model, path, f"parameters[{k}]")
        # (As `Parameter.check`: a scalar would fill a whole leaf, e.g. a zero quaternion.)
        if target.shape not in ((), (1,)) and target.elements is None:
            raise ValueError(
                f"parameters[{k}]: path {path!r} is a leaf of shape {target.shape}; a parameter "
                "is a scalar: name one element (e.g. [0])"
            )
        model = _set(model, target, jnp.asarray(float(value)))
    return model


def save_parameters(path, values: dict, **info) -> None:
    """Write tuned values (path -> value) as JSON, with free-form `info` (loss, source)."""
    import json
    import pathlib

    doc = {"format": PARAMS_FORMAT, "parameters": {k: float(v) for k, v in values.items()}}
    doc |= info
    pathlib.Path(path).write_text(json.dumps(doc, indent=1, default=float) + "\n")


def load_parameters(path) -> dict[str, float]:
    """Read a file written by `save_parameters` (or `launchjax tune`): path -> value."""
    import json
    import pathlib

    try:
        doc = json.loads(pathlib.Path(path).read_text())
    except OSError as err:
        raise ValueError(f"{path}: cannot read the parameter file: {err.strerror}") from err
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not a launchjax parameter file (not JSON: {err})") from err
    if (
        not isinstance(doc, dict)
        or doc.get("format") != PARAMS_FORMAT
        or not isinstance(doc.get("parameters"), dict)
    ):
        raise ValueError(f"{path}: not a launchjax parameter file (format {PARAMS_FORMAT})")
    out = {}
    for k, v in doc["parameters"].items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ValueError(f"{path}: parameter {k!r} = {v!r} must be a finite number")
        out[k] = float(v)
    return out
