"""Tuning files: a campaign file (see `montecarlo_config`) with a [tune] table.

    scenario = "falcon9_ft"            # or a scenario file with the tables below added
    [tune]        steps = 100, learning_rate = 0.05 (Adam, decaying 10x over the run),
                  samples = 0 (nominal flight; >= 2: robust over that many dispersed samples
                  of the campaign), aggregate = "mean" | "mean_std" | "cvar", k = 1,
                  alpha = 0.1, resample = false, adjoint = "reverse" | "checkpointed" | "forward"
    [[tune.parameter]]  path, transform = "linear" | "positive" | "bounded", scale, lo and hi
                        (bounded only)
    [[tune.term]]       type = "target" (outcome, target, scale) | "limit" (outcome, limit,
                        scale, side = "upper" | "lower") | "minimize" (outcome, scale) |
                        "path_max" (channel, scale, sharpness) | "path_integral" (channel,
                        scale) | "track" (channel, scale, reference = a CSV with a time_s
                        column and the channel's, e.g. a `launchjax run` trajectory; relative
                        to this file; linear in time onto the output times, NaN outside its
                        span); weight = 1

Outcome names are the per-sample summary columns (`montecarlo.flight_summary`); channels
those of `Trajectory.channels` (added to the campaign's histories as needed).
"""

from __future__ import annotations

import pathlib
import tomllib

import numpy as np
import optax

from launchjax._toml import ScenarioError, Table
from launchjax.tuning import (
    ADJOINTS,
    Limit,
    Minimize,
    Parameter,
    PathIntegral,
    PathMax,
    Target,
    Track,
    Tuner,
)

__all__ = ["load_tuning"]


def _reference(file: pathlib.Path, channel: str, ts, where: str) -> tuple[float, ...]:
    """The channel's column of a trajectory CSV, linear in time onto ts (NaN outside)."""
    if not file.is_file():
        raise ScenarioError(f"{where}: no file {str(file)!r}")
    with open(file) as f:
        names = f.readline().strip().split(",")
    for name in ("time_s", channel):
        if name not in names:
            raise ScenarioError(f"{where} {file}: no column {name!r} (columns: {names})")
    try:
        table = np.loadtxt(file, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as err:
        raise ScenarioError(f"{where} {file}: not a table of numbers: {err}") from err
    t, x = table[:, names.index("time_s")], table[:, names.index(channel)]
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise ScenarioError(f"{where} {file}: time_s must increase, with >= 2 rows")
    return tuple(np.interp(ts, t, x, left=np.nan, right=np.nan))


def _term(t: Table, base: pathlib.Path, ts):
    kind = t.choice("type", {"target", "limit", "minimize", "path_max", "path_integral", "track"})
    weight = t.get("weight", 1.0)
    scale = t.get("scale", lo=0, strict_lo=True)
    if kind == "track":
        channel = t.text("channel")
        where = t._key("reference")
        reference = _reference(base / t.text("reference"), channel, ts, where)
        return Track(channel, reference, scale, weight)
    if kind in ("path_max", "path_integral"):
        channel = t.text("channel")
        if kind == "path_max":
            return PathMax(channel, scale, t.get("sharpness", 20.0, lo=0, strict_lo=True), weight)
        return PathIntegral(channel, scale, weight)
    outcome = t.text("outcome")
    if kind == "target":
        return Target(outcome, t.get("target"), scale, weight)
    if kind == "limit":
        side = t.choice("side", {"upper", "lower"}, "upper")
        return Limit(outcome, t.get("limit"), scale, side, weight)
    return Minimize(outcome, scale, weight)


def load_tuning(config) -> tuple[Tuner, dict]:
    """(Tuner, run options: steps and optimizer) from a tuning file."""
    from launchjax.montecarlo_config import load_campaign

    path = pathlib.Path(config)
    if not path.exists():
        raise ScenarioError(f"no tuning file {config!r}")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from err
    try:
        tune = Table(data.get("tune", {}), "tune")
        params = []
        for p in tune.tables("parameter"):
            transform = p.choice("transform", {"linear", "positive", "bounded"}, "linear")
            # lo and hi are the bounded transform's only: given to another, they are unknown
            # keys (they bounded nothing, silently).
            bounds = (p.get("lo"), p.get("hi")) if transform == "bounded" else (None, None)
            params.append(
                Parameter(
                    p.text("path"), transform, p.get("scale", 1.0, lo=0, strict_lo=True), *bounds
                )
            )
            p.done()
        mc = load_campaign(path)
        terms = []
        for t in tune.tables("term"):
            terms.append(_term(t, path.parent, mc.ts))
            t.done()
        if not params or not terms:
            raise ScenarioError("tune: give at least one [[tune.parameter]] and one [[tune.term]]")
        steps = tune.integer("steps", 100, lo=1)
        rate = tune.get("learning_rate", 0.05, lo=0, strict_lo=True)
        samples = tune.integer("samples", 0, lo=0)
        options = dict(
            samples=None if samples == 0 else samples,
            aggregate=tune.choice("aggregate", {"mean", "mean_std", "cvar"}, "mean"),
            k=tune.get("k", 1.0),
            alpha=tune.get("alpha", 0.1, lo=0, strict_lo=True, hi=1),
            adjoint=tune.choice("adjoint", set(ADJOINTS), "reverse"),
        )
        tune.used.add("resample")
        resample = tune.data.get("resample", False)
        if not isinstance(resample, bool):
            raise ScenarioError("tune.resample must be true or false")
        tune.done()
        channels = sorted({t.channel for t in terms if hasattr(t, "channel")})
        known = set(mc._channel_names())
        for k, term in enumerate(terms):
            if hasattr(term, "channel") and term.channel not in known:
                raise ScenarioError(
                    f"tune.term[{k}].channel = {term.channel!r} is not a channel; known: "
                    f"{', '.join(sorted(known))}"
                )
        if channels:
            mc = mc.replace(history_channels=sorted(set(mc.history_channels) | set(channels)))
        try:
            tuner = Tuner(mc, params, terms, resample=resample, **options)
        except ValueError as err:
            raise ScenarioError(str(err)) from err
    except ScenarioError as err:
        raise ScenarioError(f"{path}: {err}") from err
    optimizer = optax.adam(optax.exponential_decay(rate, steps, 0.1))
    return tuner, {"steps": steps, "optimizer": optimizer}
