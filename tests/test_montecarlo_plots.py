"""montecarlo_plots writes the expected PNG files, and skips the plots without data.

Synthetic per-sample columns through `MonteCarloResult.from_columns`: no flights are flown.
"""

import numpy as np
import pytest

from launchjax.montecarlo import MonteCarloResult, SampleStatus
from launchjax.plots import montecarlo_plots

pytest.importorskip("matplotlib")

PNG = b"\x89PNG\r\n\x1a\n"


def synthetic_columns(n=40, n_times=30, suborbital=True, histories=True, seed=0):
    """Columns shaped like `MonteCarlo.run_indices` output; the last two samples failed."""
    rng = np.random.default_rng(seed)
    status = np.zeros(n, np.int8)
    status[-2:] = (SampleStatus.ground_impact, SampleStatus.excessive_alpha)
    cols = {
        "index": np.arange(n),
        "status": status,
        "max_qbar_pa": rng.normal(32e3, 1e3, n),
        "max_qbar_alpha_pa_rad": rng.normal(2e3, 300.0, n),
        "cutoff_altitude_m": rng.normal(75e3, 800.0, n),
        "cutoff_speed_inertial_m_s": rng.normal(2700.0, 20.0, n),
        "cutoff_flight_path_angle_rad": rng.normal(0.45, 0.01, n),
        "impact_latitude_rad": np.full(n, np.nan),
        "impact_longitude_rad": np.full(n, np.nan),
        "impact_downrange_m": np.full(n, np.nan),
        "disp.thrust_1": rng.normal(0.0, 0.01, n),
    }
    if suborbital:
        cols["impact_latitude_rad"] = 0.5 + rng.normal(0.0, 1e-3, n)
        cols["impact_longitude_rad"] = -1.4 + rng.normal(0.0, 2e-3, n)
        cols["impact_downrange_m"] = rng.normal(600e3, 5e3, n)
    if histories:
        s = np.linspace(0.0, 1.0, n_times)
        scale = 1.0 + 0.02 * rng.normal(size=(n, 1))
        alt = 80e3 * s * scale
        down = 150e3 * s**2 * scale
        alt[-1, n_times // 2 :] = np.nan  # a flight that ended early
        cols["hist.altitude_m"], cols["hist.downrange_m"] = alt, down
    return cols


def names(paths):
    return sorted(p.name for p in paths)


def test_writes_every_plot(tmp_path):
    result = MonteCarloResult.from_columns(synthetic_columns(), np.arange(30.0), 100)
    paths = montecarlo_plots(result, tmp_path / "plots", prefix="mc_")
    assert names(paths) == [
        "mc_cutoff_ellipse.png",
        "mc_impact_ellipse.png",
        "mc_outcome_histograms.png",
        "mc_trajectory_fan.png",
    ]
    for p in paths:
        assert p.parent == tmp_path / "plots"
        assert p.read_bytes()[:8] == PNG


def test_skips_plots_without_data(tmp_path):
    """An orbit (impact columns all NaN) without histories, one outcome all NaN."""
    cols = synthetic_columns(suborbital=False, histories=False)
    cols["cutoff_flight_path_angle_rad"][:] = np.nan
    result = MonteCarloResult.from_columns(cols, np.arange(30.0), 0)
    assert names(montecarlo_plots(result, tmp_path)) == [
        "cutoff_ellipse.png",
        "outcome_histograms.png",
    ]


def test_every_sample_failed(tmp_path):
    """No ok sample: only the fan (all failed) is drawn, nothing crashes."""
    cols = synthetic_columns(n=5)
    cols["status"][:] = SampleStatus.max_steps
    result = MonteCarloResult.from_columns(cols, np.arange(30.0), 3)
    assert names(montecarlo_plots(result, tmp_path)) == ["trajectory_fan.png"]


def test_impact_offsets_across_the_antimeridian():
    import pandas as pd

    from launchjax.constants import WGS84_A
    from launchjax.montecarlo_report import impact_offsets

    # Four impacts 0.001 and 0.003 rad either side of 180 deg E/W, at 10 deg N: 6.3 and
    # 18.8 km east and west of their mean (before: the mean near 0 deg, offsets 20 000 km).
    d = np.array([-0.003, -0.001, 0.001, 0.003])
    lon = np.where(d < 0, np.pi + d, -np.pi + d)
    lat = np.full(4, np.deg2rad(10.0))
    table = pd.DataFrame({"impact_latitude_rad": lat, "impact_longitude_rad": lon})
    east, north, mask = impact_offsets(table, np.ones(4, bool))
    assert mask.all()
    np.testing.assert_allclose(east, WGS84_A * np.cos(lat[0]) * d, rtol=1e-9)
    np.testing.assert_allclose(north, 0.0, atol=1e-6)


def test_report_centres_and_headings_across_the_antimeridian():
    from launchjax.montecarlo_report import report

    # Four impacts within 0.1 deg of +-180 deg, and a due-south ascent's cut-off headings
    # within 0.2 deg of 180 deg (atan2 gives +-pi): before, the centre came out at 0 deg and
    # the headings' mean at 0 deg with a 208 deg spread.
    lon = np.radians([179.9, -179.9, 179.95, -179.95])
    heading = np.radians([179.9, -179.9, 179.8, -179.8])
    cols = {
        "index": np.arange(4),
        "status": np.zeros(4, np.int8),
        "impact_latitude_rad": np.radians([10.0, 10.1, 10.05, 9.95]),
        "impact_longitude_rad": lon,
        "cutoff_heading_rad": heading,
    }
    rep = report(MonteCarloResult.from_columns(cols, np.zeros(1), 0))
    centre = rep["ellipses"]["impact_east_north_m"]["center_longitude_rad"]
    assert abs(abs(centre) - np.pi) < 1e-12  # the mean of the four, at 180 deg
    h = rep["outcomes"]["cutoff_heading_rad"]
    unwrapped = np.radians([179.9, 180.1, 179.8, 180.2])
    assert h["mean"] == pytest.approx(np.pi, abs=1e-12)
    assert h["std"] == pytest.approx(np.std(unwrapped, ddof=1), rel=1e-9)
    assert h["min"] == pytest.approx(unwrapped.min()) and h["max"] == pytest.approx(unwrapped.max())
