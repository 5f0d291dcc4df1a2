"""The statistics engineers report from a Monte Carlo run: outcomes, failures, ellipses.

`report(result)` is JSON-ready (SI units, the column names of the per-sample table);
`format_report` prints it with km, degrees and kPa where engineers read them.

- outcomes: `stats.describe` (mean, sigma, min/max, percentiles including the 0.135 % and
  99.865 % "3-sigma" ones) of the key summary columns over the `ok` samples (the cut-off
  heading unwrapped around its circular mean, so that a due-south cloud straddling +-180 deg
  has its own spread, not 200 deg);
- failures: counts per `SampleStatus`, the failure rate with its one-sided 90 % upper bound;
- ellipses: 3-sigma dispersion ellipses of the impact point (east/north offsets from its mean
  [m], for sub-orbital flights) and of the cut-off (altitude, inertial speed) pair;
- sample-size advice: how many samples, with the failures seen, show success probability
  0.99865 with 90 % confidence (Hanson & Beard, NASA/TP-2010-216447).
"""

from __future__ import annotations

import numpy as np

from launchjax import stats
from launchjax.constants import WGS84_A
from launchjax.numerics import wrap_angle

__all__ = ["report", "format_report", "KEY_COLUMNS"]

KEY_COLUMNS = (
    "event.liftoff_s",
    "max_qbar_pa",
    "max_qbar_time_s",
    "max_qbar_alpha_pa_rad",
    "max_alpha_rad",
    "max_gimbal_rad",
    "cutoff_time_s",
    "cutoff_altitude_m",
    "cutoff_speed_inertial_m_s",
    "cutoff_flight_path_angle_rad",
    "cutoff_heading_rad",
    "cutoff_downrange_m",
    "cutoff_mass_kg",
    "orbit_perigee_altitude_m",
    "orbit_apogee_altitude_m",
    "orbit_inclination_rad",
    "impact_downrange_m",
)


def _ellipse_dict(e) -> dict:
    return {
        "center": e.center.tolist(),
        "semi_axes": e.semi_axes.tolist(),
        "angle_rad": float(e.angle_rad),
        "n_sigma": float(e.n_sigma),
        "probability": float(e.probability),
    }


WRAPPED = ("cutoff_heading_rad",)
"""Angle columns that wrap at +-pi: described unwrapped around their circular mean."""


def _unwrapped(angles: np.ndarray) -> np.ndarray:
    """Angles [rad] as their circular mean plus their wrapped differences from it, so that
    values on both sides of +-pi are neighbours (the mean may then lie beyond pi)."""
    center = np.arctan2(np.mean(np.sin(angles)), np.mean(np.cos(angles)))
    return center + wrap_angle(angles - center)


def impact_offsets(table, ok) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(east [m], north [m], mask): impact points as offsets from their mean (local tangent
    plane on a sphere of the WGS 84 equatorial radius)."""
    lat = table["impact_latitude_rad"].to_numpy() if "impact_latitude_rad" in table else None
    if lat is None:
        return np.zeros(0), np.zeros(0), np.zeros(0, bool)
    lon = table["impact_longitude_rad"].to_numpy()
    mask = ok & np.isfinite(lat) & np.isfinite(lon)
    if mask.sum() < 3:
        return np.zeros(len(lat)), np.zeros(len(lat)), mask
    # Longitudes as differences from one impact, wrapped to [-pi, pi): impacts on both
    # sides of the antimeridian (+-180 deg) are neighbours, not 2 pi apart.
    lat0, lon0 = np.mean(lat[mask]), _unwrapped(lon[mask]).mean()
    east = np.where(mask, WGS84_A * np.cos(lat0) * wrap_angle(lon - lon0), 0.0)
    north = np.where(mask, WGS84_A * (lat - lat0), 0.0)
    return east, north, mask


def report(result) -> dict:
    """JSON-ready statistics of a `MonteCarloResult` (see the module docstring)."""
    table = result.table
    ok = result.ok
    out = {
        "n": int(len(table)),
        "status": result.status_counts(),
        "failure_rate": stats.failure_rate(ok),
        "samples_needed_for_0.99865_at_90": stats.required_samples(0.99865, 0.9, int((~ok).sum())),
        "outcomes": {},
        "ellipses": {},
    }
    for c in KEY_COLUMNS:
        if c in table:
            mask = ok & np.isfinite(table[c].to_numpy())
            if mask.sum() >= 2:
                x = table[c].to_numpy().copy()
                if c in WRAPPED:
                    x[mask] = _unwrapped(x[mask])
                out["outcomes"][c] = stats.describe(x, mask=mask)
    east, north, mask = impact_offsets(table, ok)
    if mask.sum() >= 3:
        e = stats.dispersion_ellipse(east, north, mask=mask)
        out["ellipses"]["impact_east_north_m"] = _ellipse_dict(e) | {
            "center_latitude_rad": float(np.mean(table["impact_latitude_rad"][mask])),
            "center_longitude_rad": float(
                wrap_angle(_unwrapped(table["impact_longitude_rad"].to_numpy()[mask]).mean())
            ),
        }
    pair = ("cutoff_altitude_m", "cutoff_speed_inertial_m_s")
    if all(c in table for c in pair):
        x, y = (table[c].to_numpy() for c in pair)
        m = ok & np.isfinite(x) & np.isfinite(y)
        if m.sum() >= 3:
            out["ellipses"]["cutoff_altitude_m__speed_inertial_m_s"] = _ellipse_dict(
                stats.dispersion_ellipse(x, y, mask=m)
            )
    return out


_DISPLAY = (
    # (column suffix, scale from SI, display unit), most specific first
    ("_pa_rad", 1e-3 * 180.0 / np.pi, "kPa deg"),
    ("_m_s", 1.0, "m/s"),
    ("_pa", 1e-3, "kPa"),
    ("_rad", 180.0 / np.pi, "deg"),
    ("_kg", 1.0, "kg"),
    ("_m", 1e-3, "km"),
    ("_s", 1.0, "s"),
)


def _display(column: str) -> tuple[float, str]:
    for suffix, scale, unit in _DISPLAY:
        if column.endswith(suffix):
            return scale, unit
    return 1.0, ""


def format_report(rep: dict) -> str:
    """The report as aligned text (display units)."""
    fr = rep["failure_rate"]
    status = ", ".join(f"{k} {v}" for k, v in rep["status"].items())
    lines = [
        f"samples       {rep['n']}  ({status})",
        f"failures      {fr['failures']} = {100 * fr['rate']:.2f} % (90 % upper bound "
        f"{100 * fr['upper_bound_90']:.2f} %); samples to show 0.99865 at 90 % confidence "
        f"with these failures: {rep['samples_needed_for_0.99865_at_90']}",
        f"{'outcome':38s} {'unit':>7s} {'mean':>11s} {'sigma':>10s} {'min':>11s} "
        f"{'p0.135':>11s} {'p99.865':>11s} {'max':>11s}",
    ]
    for c, d in rep["outcomes"].items():
        scale, unit = _display(c)
        vals = [d[k] * scale for k in ("mean", "std", "min", "p0.135", "p99.865", "max")]
        lines.append(
            f"{c:38s} {unit:>7s} "
            + " ".join(f"{v:11.4g}" if k != 1 else f"{v:10.3g}" for k, v in enumerate(vals))
        )
    for name, e in rep["ellipses"].items():
        a, b = e["semi_axes"]
        lines.append(
            f"3-sigma ellipse {name}: semi-axes {a:.4g}, {b:.4g} (SI units), "
            f"major axis at {np.degrees(e['angle_rad']):.1f} deg"
        )
    return "\n".join(lines)
