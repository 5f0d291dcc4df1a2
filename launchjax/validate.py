"""Validation against the NASA NESC 6-DOF atmospheric check cases (NASA/TM-2015-218675).

For each check case with reference data in the package (01, 02, 03, 06, 09; `data/nesc/`,
provenance in `tools/import_nesc.py`), fly the built-in scenario `nesc_XX`, read every
reference simulation's time history (SIM 01..06, US customary units) and convert it to SI,
and compare, channel by channel, at every 0.1 s of the 30 s flight:

    median(t), lo(t) = min(t), hi(t) = max(t)     over the sims that carry the channel
    spread(t) = hi(t) - lo(t)                     the family's own disagreement
    dev(t)    = ours(t) - median(t)
    inside(t) = lo - w <= ours <= hi + w,  w = spread + floor

i.e. the envelope of the reference sims widened by no more than the family's own spread
(the acceptance criterion). `floor` = 1e-12 |median| + 1e-12 (SI units) is float64 round-off
only: it matters solely where every sim prints the same number (t = 0, exact symmetries),
where the spread is 0 and no computed value could otherwise be "inside". Angles (Euler
angles, longitude) are compared on the circle: every value is unwrapped next to the first
sim's before the statistics and dev is wrapped into (-pi, pi].

`excess` = max over t of (distance outside [lo, hi]) / w: 0 inside the raw envelope, <= 1
inside the widened one. A channel passes when excess <= 1 at every time.

Unit conversions (exact by definition, NIST SP 811): ft = 0.3048 m, lbf = 4.4482216152605 N,
slug = lbf s^2/ft, kt = 1852/3600 m/s, degR = 5/9 K. (The README's factors are these,
rounded.)

`main` is the `launchjax validate` command: it prints the table, writes it as CSV and JSON
and, when matplotlib is importable, one PNG per case (each sim's and our deviation from the
family median, per channel, over the widened envelope).
"""

from __future__ import annotations

import csv
import dataclasses
import gzip
import importlib.resources
import json
import math
import pathlib
import sys

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from launchjax.numerics import wrap_angle
from launchjax.scenario import Scenario, load_scenario
from launchjax.simulate import simulate

__all__ = [
    "CASES",
    "CHANNELS",
    "compare_to_family",
    "fly",
    "format_table",
    "load_case",
    "main",
    "reference_data",
    "summary_markdown",
    "validate_case",
]

CASES = {
    "01": "dropped sphere, no drag",
    "02": "tumbling brick, no damping",
    "03": "tumbling brick, rate damping",
    "06": "dropped sphere with drag, WGS-84 rotating Earth",
    "09": "sphere shot eastward along the Equator",
}
"""Check cases with reference data in the package: id -> short description."""

_FT = 0.3048
_LBF = 4.4482216152605
_SLUG = _LBF / _FT  # kg (lbf s^2 / ft)
_DEG = math.pi / 180.0
_KT = 1852.0 / 3600.0
_REL_FLOOR = 1e-12
_ABS_FLOOR = 1e-12
_GRID = 0.1  # s, the common output cadence


@dataclasses.dataclass(frozen=True)
class Channel:
    """One compared channel: our name, the references' column, column -> SI factor."""

    name: str
    column: str
    factor: float
    unit: str
    angle: bool = False


CHANNELS = (
    Channel("altitude_m", "altitudeMsl_ft", _FT, "m"),
    Channel("latitude_rad", "latitude_deg", _DEG, "rad"),
    Channel("longitude_rad", "longitude_deg", _DEG, "rad", angle=True),
    Channel("v_n_m_s", "feVelocity_ft_s_X", _FT, "m/s"),
    Channel("v_e_m_s", "feVelocity_ft_s_Y", _FT, "m/s"),
    Channel("v_d_m_s", "feVelocity_ft_s_Z", _FT, "m/s"),
    Channel("yaw_rad", "eulerAngle_deg_Yaw", _DEG, "rad", angle=True),
    Channel("pitch_rad", "eulerAngle_deg_Pitch", _DEG, "rad"),
    Channel("roll_rad", "eulerAngle_deg_Roll", _DEG, "rad", angle=True),
    Channel("p_rad_s", "bodyAngularRateWrtEi_deg_s_Roll", _DEG, "rad/s"),
    Channel("q_rad_s", "bodyAngularRateWrtEi_deg_s_Pitch", _DEG, "rad/s"),
    Channel("r_rad_s", "bodyAngularRateWrtEi_deg_s_Yaw", _DEG, "rad/s"),
    Channel("density_kg_m3", "airDensity_slug_ft3", _SLUG / _FT**3, "kg/m^3"),
    Channel("pressure_pa", "ambientPressure_lbf_ft2", _LBF / _FT**2, "Pa"),
    Channel("temperature_k", "ambientTemperature_dgR", 5.0 / 9.0, "K"),
    Channel("speed_of_sound_m_s", "speedOfSound_ft_s", _FT, "m/s"),
    Channel("mach", "mach", 1.0, "-"),
    Channel("qbar_pa", "dynamicPressure_lbf_ft2", _LBF / _FT**2, "Pa"),
    Channel("airspeed_m_s", "trueAirspeed_nmi_h", _KT, "m/s"),
)
"""The channels compared, wherever at least two reference sims carry them."""


# --- our flights ---------------------------------------------------------------------------


@eqx.filter_jit
def _fly(vehicle, env, y0, t0, t1, ts, solver, tolerance, max_steps, events):
    traj = simulate(
        vehicle,
        env,
        y0,
        t0=t0,
        t1=t1,
        ts=ts,
        solver=solver,
        tolerance=tolerance,
        max_steps=max_steps,
        events=events,
    )
    return traj, traj.channels()


def fly(scenario: Scenario, t_final: float | None = None):
    """Fly a scenario compiled once per model structure: (Trajectory, channels as NumPy).

    The same as `scenario.simulate()` followed by `Trajectory.channels()`, but jit-compiled
    with the times and the Earth rate as traced values, so scenarios that differ only in
    numbers (cases 01/06/09/10, 02/03, 04/05) share one compilation.

    Args:
        scenario: a loaded scenario.
        t_final: stop earlier than the scenario's t_final [s] (same number of output times).
    """
    t1 = scenario.t1 if t_final is None else float(t_final)
    ts = scenario.ts if t_final is None else np.linspace(scenario.t0, t1, len(scenario.ts))
    env = eqx.tree_at(
        lambda e: (e.omega, e.angle0),
        scenario.env,
        (jnp.asarray(scenario.env.omega, float), jnp.asarray(scenario.env.angle0, float)),
    )
    traj, ch = _fly(
        scenario.vehicle,
        env,
        scenario.y0,
        jnp.asarray(scenario.t0, float),
        jnp.asarray(t1, float),
        jnp.asarray(ts, float),
        scenario.solver,
        scenario.tolerance,
        scenario.max_steps,
        scenario.events,
    )
    return traj, {k: np.asarray(v) for k, v in ch.items()}


def load_case(case_id) -> Scenario:
    """The built-in scenario `nesc_XX` of NESC atmospheric check case XX (1..10)."""
    path = importlib.resources.files("launchjax") / "data" / "scenarios"
    path = path / f"nesc_{int(case_id):02d}.toml"
    if not path.is_file():
        raise ValueError(f"no built-in scenario for NESC case {case_id!r}")
    return load_scenario(pathlib.Path(str(path)))


# --- reference data ------------------------------------------------------------------------


def _case_id(case) -> str:
    text = str(case).strip()
    if not text.isdigit() or f"{int(text):02d}" not in CASES:
        raise ValueError(
            f"no NESC reference data for case {case!r}; cases with data: {', '.join(CASES)}"
        )
    return f"{int(text):02d}"


def reference_data(case_id, n: int = 301) -> dict[str, dict[str, np.ndarray]]:
    """Every reference sim of a case on the 0.1 s grid, in the CSVs' own units.

    Returns sim id ("01".."06") -> column -> (n,) values at t = 0, 0.1, ... (NaN where a
    sim has no row). Times are rounded to the grid (SIM 05's are float32-like).
    """
    case_id = _case_id(case_id)
    root = importlib.resources.files("launchjax") / "data" / "nesc"
    out = {}
    prefix = f"Atmos_{case_id}_sim_"
    for entry in sorted(root.iterdir(), key=lambda p: p.name):
        if not (entry.name.startswith(prefix) and entry.name.endswith(".csv.gz")):
            continue
        sim = entry.name[len(prefix) : -len(".csv.gz")]
        with entry.open("rb") as raw, gzip.open(raw, "rt", newline="") as f:
            rows = list(csv.reader(f))
        header = rows[0]
        table = np.array(
            [[float(x) if x.strip() else np.nan for x in r] for r in rows[1:] if r],
            dtype=float,
        )
        k = np.rint(table[:, 0] / _GRID).astype(int)
        on_grid = (np.abs(table[:, 0] - k * _GRID) < 1e-3) & (k >= 0) & (k < n)
        columns = {}
        for j, name in enumerate(header):
            col = np.full(n, np.nan)
            # first row per grid time wins
            idx, first = np.unique(k[on_grid], return_index=True)
            col[idx] = table[on_grid][first, j]
            columns[name] = col
        out[sim] = columns
    return out


# --- comparison ----------------------------------------------------------------------------


def compare_to_family(ours: np.ndarray, refs: np.ndarray, angle: bool = False) -> dict:
    """Our time series against a family of reference series (the acceptance criterion).

    Args:
        ours: (n_t,) our values (SI).
        refs: (n_sims, n_t) the reference sims' values (SI; NaN where a sim has none).
        angle: compare on the circle [rad] (unwrap next to the first sim, wrap dev).

    Returns:
        dict of (n_t,) arrays: median; lo, hi (min and max minus the median); dev (ours minus
        the median); spread (hi - lo); width (spread + round-off floor, the allowed widening);
        excess (distance of ours outside [lo, hi] over width: inside iff <= 1); refs_rel
        ((n_sims, n_t) the refs minus the median).
    """
    if angle:
        base = refs[0]
        refs = base + wrap_angle(refs - base)
        ours = base + wrap_angle(ours - base)
    median = np.nanmedian(refs, axis=0)
    lo = np.nanmin(refs, axis=0) - median
    hi = np.nanmax(refs, axis=0) - median
    dev = ours - median
    if angle:
        dev = wrap_angle(dev)
    spread = hi - lo
    width = spread + _REL_FLOOR * np.abs(median) + _ABS_FLOOR
    outside = np.maximum(np.maximum(dev - hi, lo - dev), 0.0)
    excess = outside / width
    return dict(
        median=median,
        lo=lo,
        hi=hi,
        dev=dev,
        spread=spread,
        width=width,
        excess=excess,
        refs_rel=refs - median,
    )


def validate_case(case_id, flight=None, with_series: bool = False) -> list[dict]:
    """Compare our flight of an NESC case with its reference sims, one row per channel.

    Args:
        case_id: "01", "02", "03", "06" or "09" (or the int).
        flight: precomputed `fly(scenario)` result (default: fly the built-in scenario).
        with_series: also return each row's time series (key "series") for plots.

    Returns:
        Rows (dicts): case, channel, unit, sims (ids carrying the channel), max_abs_dev (max
        over t of |ours - median|), t_max_dev, spread_at_max_dev, max_spread, excess (see
        the module docstring), t_worst, dev_at_worst, spread_at_worst (where the excess is
        largest; the time of max |dev| when ours never leaves [min, max]), inside (bool: at
        every 0.1 s within the widened envelope).
    """
    case_id = _case_id(case_id)
    refs = reference_data(case_id)
    _, ch = fly(load_case(case_id)) if flight is None else flight
    if len(ch["time_s"]) != 301:
        raise ValueError(f"case {case_id}: expected 301 output times, got {len(ch['time_s'])}")
    rows = []
    for spec in CHANNELS:
        sims = [s for s, cols in refs.items() if spec.column in cols]
        data = np.stack([refs[s][spec.column] * spec.factor for s in sims]) if sims else None
        if data is None or len(sims) < 2:
            continue
        ok_t = np.sum(np.isfinite(data), axis=0) >= 2
        stats = compare_to_family(ch[spec.name], data, spec.angle)
        excess = np.where(ok_t, stats["excess"], 0.0)
        excess = np.where(np.isfinite(excess), excess, np.inf)
        abs_dev = np.where(ok_t, np.abs(stats["dev"]), 0.0)
        k = int(np.nanargmax(abs_dev))
        w = int(np.argmax(excess)) if np.max(excess) > 0 else k
        row = dict(
            case=case_id,
            channel=spec.name,
            unit=spec.unit,
            sims=" ".join(sims),
            max_abs_dev=float(abs_dev[k]),
            t_max_dev=float(ch["time_s"][k]),
            spread_at_max_dev=float(stats["spread"][k]),
            max_spread=float(np.nanmax(np.where(ok_t, stats["spread"], np.nan))),
            excess=float(np.max(excess)),
            t_worst=float(ch["time_s"][w]),
            dev_at_worst=float(stats["dev"][w]),
            spread_at_worst=float(stats["spread"][w]),
            inside=bool(np.all(excess <= 1.0)),
        )
        if with_series:
            row["series"] = dict(time=ch["time_s"], sims=sims, **stats)
        rows.append(row)
    return rows


# --- reporting -----------------------------------------------------------------------------

_COLUMNS = (
    ("case", "{}", 4),
    ("channel", "{}", 18),
    ("unit", "{}", 6),
    ("sims", "{}", 17),
    ("max_abs_dev", "{:.3g}", 10),
    ("t_max_dev", "{:.1f}", 5),
    ("spread_at_max_dev", "{:.3g}", 10),
    ("max_spread", "{:.3g}", 10),
    ("excess", "{:.3f}", 7),
    ("inside", "{}", 6),
)
_HEADINGS = {
    "max_abs_dev": "max|dev|",
    "t_max_dev": "at t",
    "spread_at_max_dev": "spread@t",
    "max_spread": "max spread",
}


def format_table(rows: list[dict]) -> str:
    """The rows as a fixed-width text table."""
    head = "  ".join(f"{_HEADINGS.get(k, k):<{w}}" for k, _, w in _COLUMNS)
    lines = [head, "-" * len(head)]
    for row in rows:
        cells = []
        for key, fmt, width in _COLUMNS:
            value = "yes" if row[key] is True else "NO" if row[key] is False else row[key]
            cells.append(f"{fmt.format(value):<{width}}")
        lines.append("  ".join(cells))
    return "\n".join(lines)


def _write_table(rows, out: pathlib.Path) -> None:
    keys = [k for k in rows[0] if k != "series"]
    with (out / "validation.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows({k: r[k] for k in keys} for r in rows)
    (out / "validation.json").write_text(
        json.dumps([{k: r[k] for k in keys} for r in rows], indent=1) + "\n"
    )
    (out / "validation.md").write_text(summary_markdown(rows))


def summary_markdown(rows: list[dict]) -> str:
    """One markdown table row per case: channels compared, the worst channel (largest
    excess) with its deviation and the family spread there, altitude, and the verdict."""
    lines = [
        "| case | vehicle / flight | channels | worst channel (excess) | at t [s] "
        "| its dev from median | family spread there | altitude max \\|dev\\| / max spread "
        "| inside |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for case_id in dict.fromkeys(r["case"] for r in rows):
        case = [r for r in rows if r["case"] == case_id]
        worst = max(case, key=lambda r: r["excess"])
        alt = next(r for r in case if r["channel"] == "altitude_m")
        inside = all(r["inside"] for r in case)
        unit = "" if worst["unit"] == "-" else f" {worst['unit']}"
        lines.append(
            f"| {case_id} | {CASES[case_id]} | {len(case)} | {worst['channel']} "
            f"({worst['excess']:.2f}) | {worst['t_worst']:.1f} "
            f"| {worst['dev_at_worst']:.3g}{unit} | {worst['spread_at_worst']:.3g}{unit} "
            f"| {alt['max_abs_dev']:.3g} m / {alt['max_spread']:.3g} m "
            f"| {'yes' if inside else '**NO**'} |"
        )
    return "\n".join(lines) + "\n"


def _plot_case(case_id: str, rows: list[dict], out: pathlib.Path) -> pathlib.Path:
    from matplotlib.figure import Figure

    n = len(rows)
    ncol = 4
    nrow = -(-n // ncol)
    fig = Figure(figsize=(4.2 * ncol, 2.6 * nrow), layout="constrained")
    for i, row in enumerate(rows):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        s = row["series"]
        t = s["time"]
        ax.fill_between(
            t, s["lo"] - s["width"], s["hi"] + s["width"], color="0.9", label="widened envelope"
        )
        ax.fill_between(t, s["lo"], s["hi"], color="0.75", label="sims min-max")
        for sim, rel in zip(s["sims"], s["refs_rel"]):
            ax.plot(t, rel, lw=0.8, label=f"SIM {sim}")
        ax.plot(t, s["dev"], color="k", lw=1.6, label="launchjax")
        ax.set_title(f"{row['channel']} - median [{row['unit']}]", fontsize=9)
        ax.tick_params(labelsize=7)
        ax.set_xlabel("t [s]", fontsize=7)
        if i == 0:
            ax.legend(fontsize=6, loc="best")
    fig.suptitle(f"NESC check case {case_id}: {CASES[case_id]} (deviation from the sims' median)")
    path = out / f"nesc_{case_id}.png"
    fig.savefig(path, dpi=90)
    return path


def main(output="out/validate", cases=None, plots: bool = True) -> int:
    """Run the check cases, print and write the table (and plots); 0 if all inside, else 1.

    Args:
        output: directory for validation.csv, validation.json and nesc_XX.png.
        cases: case ids to run (default all of `CASES`).
        plots: write the comparison plots (skipped, with a note, without matplotlib).
    """
    try:
        ids = [_case_id(c) for c in (cases or CASES)]
    except ValueError as err:
        print(f"launchjax validate: {err}", file=sys.stderr)
        return 2
    out = pathlib.Path(output)
    out.mkdir(parents=True, exist_ok=True)
    if plots:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            print("launchjax validate: matplotlib not installed, no plots", file=sys.stderr)
            plots = False
    all_rows = []
    for case_id in ids:
        rows = validate_case(case_id, with_series=plots)
        all_rows += rows
        if plots:
            _plot_case(case_id, rows, out)
    print(format_table(all_rows))
    bad = [f"{r['case']}:{r['channel']}" for r in all_rows if not r["inside"]]
    worst = max(all_rows, key=lambda r: r["excess"])
    print(
        f"\n{len(all_rows) - len(bad)}/{len(all_rows)} channels inside the widened envelope "
        f"over {len(ids)} case(s); worst excess {worst['excess']:.3f} "
        f"({worst['case']}:{worst['channel']})" + (f"; OUTSIDE: {', '.join(bad)}" if bad else "")
    )
    _write_table(all_rows, out)
    print(
        f"wrote {out / 'validation.csv'}, {out / 'validation.json'}, {out / 'validation.md'}"
        + (f", {out}/nesc_XX.png" if plots else "")
    )
    return 0 if not bad else 1
