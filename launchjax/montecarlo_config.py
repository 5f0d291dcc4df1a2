"""Monte Carlo configuration files: a scenario plus [montecarlo], [[dispersion]], [[correlation]].

Either a scenario TOML file with these tables added, or a campaign file that names its
scenario (``scenario = "falcon9_ft"`` or a path relative to the file) and may replace any of
the scenario's top-level tables (e.g. a [wind] whose strength and direction are dispersed)::

    scenario = "falcon9_ft"
    [montecarlo]   output_step_s = 1, max_steps = 4096, seed = 0, tolerance_scale and
                   step_control = "integral" | "pi" (defaults: the scenario's [simulation]
                   ones),
                   max_alpha_deg, alpha_qbar_floor_pa = 5000, max_qbar_alpha_kpa_deg,
                   ground_impact_fails (default: true for launch vehicles),
                   history_channels = [...], history_samples = 0,
                   batching = "map" | "vmap" (`MonteCarlo`)
    [[dispersion]] name, path (a string or a list of strings), distribution = "normal" |
                   "truncated_normal" | "uniform" | "lognormal" | "occurrence", its parameters
                   (sigma, mean, lo, hi, median, probability, otherwise), mode = "absolute" |
                   "relative" | "factor" | "replace", per_element = false, unit = "deg"
                   (parameters given in degrees of a leaf in radians; modes "absolute" and
                   "replace" only), description
    [[correlation]] names = [...], matrix = [[...], ...]

Built-in campaigns live in ``launchjax/data/montecarlo/`` (`builtin_campaigns`).
"""

from __future__ import annotations

import math
import pathlib
import tomllib

from launchjax._toml import ScenarioError, Table
from launchjax.constants import DEG
from launchjax.dispersions import (
    DISTRIBUTIONS,
    MODES,
    Correlation,
    Dispersion,
    DispersionError,
    DispersionSet,
    LogNormal,
    Normal,
    Occurrence,
    TruncatedNormal,
    Uniform,
)
from launchjax.montecarlo import BATCHING, Limits, MonteCarlo
from launchjax.numerics import output_grid
from launchjax.simulate import MAX_STEPS, STEP_CONTROLS, Tolerance

__all__ = ["builtin_campaigns", "load_campaign", "parse_dispersions"]

_CAMPAIGN_KEYS = {"scenario", "montecarlo", "dispersion", "correlation", "tune"}


def builtin_campaigns() -> dict[str, pathlib.Path]:
    """Built-in campaign name -> path of its TOML file."""
    from launchjax.cli import builtin_files

    return builtin_files("montecarlo")


def _distribution(t: Table):
    kind = t.choice("distribution", set(DISTRIBUTIONS))
    default_mode = "factor" if kind == "lognormal" else "absolute"
    mode = t.choice("mode", set(MODES), default_mode)
    unit = t.choice("unit", {"deg", "rad", "1"}, "1")
    # A unit converts a draw that is an angle: one added to the leaf (absolute) or put in its
    # place (replace). A relative or factor draw has no unit, and an angle unit there would
    # silently rescale it.
    if unit == "deg" and mode in ("relative", "factor"):
        raise ScenarioError(
            f"{t.path}.unit = 'deg' is for mode 'absolute' or 'replace'; a {mode!r} draw has "
            f"no unit (leave unit out)"
        )
    s = DEG if unit == "deg" else 1.0
    if kind == "normal":
        dist = Normal(sigma=t.get("sigma") * s, mean=t.get("mean", 0.0) * s)
    elif kind == "truncated_normal":
        dist = TruncatedNormal(
            sigma=t.get("sigma") * s,
            lo=t.get("lo") * s,
            hi=t.get("hi") * s,
            mean=t.get("mean", 0.0) * s,
        )
    elif kind == "uniform":
        dist = Uniform(lo=t.get("lo") * s, hi=t.get("hi") * s)
    elif kind == "lognormal":
        # sigma is of log(x), without a unit; the median is x's own (an angle with "replace")
        dist = LogNormal(sigma=t.get("sigma"), median=t.get("median", 1.0) * s)
    else:
        t.used.add("otherwise")
        otherwise = t.data.get("otherwise", math.inf)
        if isinstance(otherwise, bool) or not isinstance(otherwise, int | float):
            raise ScenarioError(f"{t.path}.otherwise must be a number (inf allowed)")
        dist = Occurrence(
            probability=t.get("probability", lo=0, hi=1),
            lo=t.get("lo") * s,
            hi=t.get("hi") * s,
            otherwise=float(otherwise) * (s if math.isfinite(otherwise) else 1.0),
        )
    return dist, mode


def parse_dispersions(dispersions: list, correlations: list = ()) -> DispersionSet:
    """A `DispersionSet` from parsed [[dispersion]] and [[correlation]] tables (unchecked
    against a model: `MonteCarlo` checks the paths)."""
    top = Table({"dispersion": list(dispersions), "correlation": list(correlations)}, "")
    entries = []
    for t in top.tables("dispersion"):
        name = t.text("name")
        t.used.add("path")
        path = t.data.get("path")
        if isinstance(path, list) and path and all(isinstance(p, str) for p in path):
            path = tuple(path)
        elif not isinstance(path, str):
            raise ScenarioError(f"{t.path}.path must be a string or a list of strings")
        try:
            dist, mode = _distribution(t)
        except DispersionError as err:
            raise ScenarioError(f"{t.path} {name!r}: {err}") from err
        t.used.add("per_element")
        per_element = t.data.get("per_element", False)
        if not isinstance(per_element, bool):
            raise ScenarioError(f"{t.path}.per_element must be true or false")
        entries.append(Dispersion(name, path, dist, mode, per_element, t.text("description")))
        t.done()
    corr = []
    for t in top.tables("correlation"):
        t.used.add("names")
        names = t.data.get("names")
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise ScenarioError(f"{t.path}.names must be a list of dispersion names")
        matrix = t.vector("matrix", (len(names), len(names)))
        corr.append(Correlation(tuple(names), tuple(map(tuple, matrix.tolist()))))
        t.done()
    return DispersionSet(entries, corr)


def _limits(t: Table, default_impact: bool | None) -> Limits:
    alpha = t.get("max_alpha_deg", None, lo=0, strict_lo=True)
    qa = t.get("max_qbar_alpha_kpa_deg", None, lo=0, strict_lo=True)
    t.used.add("ground_impact_fails")
    impact = t.data.get("ground_impact_fails", default_impact)
    if impact is not None and not isinstance(impact, bool):
        raise ScenarioError(f"{t.path}.ground_impact_fails must be true or false")
    return Limits(
        max_alpha=None if alpha is None else alpha * DEG,
        alpha_qbar_floor=t.get("alpha_qbar_floor_pa", 5000.0, lo=0),
        max_qbar_alpha=None if qa is None else qa * 1e3 * DEG,  # kPa deg -> Pa rad
        ground_impact_fails=impact,
    )


def load_campaign(config, **overrides) -> MonteCarlo:
    """A `MonteCarlo` from a built-in campaign name or a TOML file (see the module docstring).

    Keyword overrides (seed, max_steps, history_samples, ...) go to `MonteCarlo`.
    """
    from launchjax.cli import builtin_scenarios
    from launchjax.scenario import parse_scenario

    known = builtin_campaigns()
    path = pathlib.Path(config)
    if str(config) in known and not path.exists():
        path = known[str(config)]
    elif not path.exists():
        raise ScenarioError(
            f"no campaign {config!r}: not a file, and the built-in campaigns are "
            f"{', '.join(sorted(known)) or 'none'}"
        )
    text = path.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from err
    # (Keyed by role, not by path: a resume may name the same file by another path.)
    sources = {"campaign": text}
    try:
        if "scenario" in data:
            ref = data["scenario"]
            if not isinstance(ref, str):
                raise ScenarioError("scenario must be a built-in scenario name or a path")
            scen_path = path.parent / ref
            if not scen_path.exists():
                builtin = builtin_scenarios()
                if ref not in builtin:
                    raise ScenarioError(
                        f"scenario = {ref!r}: no such file next to the campaign and no such "
                        f"built-in scenario ({', '.join(sorted(builtin))})"
                    )
                scen_path = builtin[ref]
            base_text = scen_path.read_text()
            sources["scenario"] = base_text
            scenario_data = tomllib.loads(base_text)
            for key, value in data.items():
                if key not in _CAMPAIGN_KEYS:
                    scenario_data[key] = value  # replaces the scenario's table
            name = scen_path.stem
        else:
            scenario_data = {k: v for k, v in data.items() if k not in _CAMPAIGN_KEYS}
            name = path.stem
        scenario = parse_scenario(scenario_data, name=name)
        mc = Table(data.get("montecarlo", {}), "montecarlo")
        dispersions = parse_dispersions(data.get("dispersion", []), data.get("correlation", []))
        limits = _limits(mc, None)
        mc.used.add("history_channels")
        channels = mc.data.get("history_channels", [])
        if not isinstance(channels, list) or not all(isinstance(c, str) for c in channels):
            raise ScenarioError("montecarlo.history_channels must be a list of channel names")
        kwargs = dict(
            output_step=mc.get("output_step_s", 1.0, lo=0, strict_lo=True),
            max_steps=mc.integer("max_steps", 4096, lo=1, hi=MAX_STEPS),
            tolerance=scenario.tolerance
            if "tolerance_scale" not in mc.data
            else Tolerance().scaled(mc.get("tolerance_scale", lo=0, strict_lo=True)),
            step_control=mc.choice("step_control", set(STEP_CONTROLS), scenario.step_control),
            seed=mc.integer("seed", 0, lo=0, hi=2**32 - 1),
            limits=limits,
            history_channels=channels,
            history_samples=mc.integer("history_samples", 0, lo=0),
            batching=mc.choice("batching", BATCHING, "map"),
            config={"name": path.stem, "sources": sources},
        )
        mc.done()
        try:
            output_grid(scenario.t0, scenario.t1, kwargs["output_step"], "montecarlo.output_step_s")
        except ValueError as err:
            raise ScenarioError(str(err)) from err
        kwargs.update(overrides)
        try:
            return MonteCarlo.from_scenario(scenario, dispersions, **kwargs)
        except ValueError as err:  # DispersionError included: names the entry
            raise ScenarioError(str(err)) from err
    except ScenarioError as err:
        raise ScenarioError(f"{path}: {err}") from err
