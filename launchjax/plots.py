"""The plots a GNC engineer looks at first (matplotlib, optional extra).

`flight_plots` draws one `Trajectory`; `montecarlo_plots` draws a `MonteCarloResult`
(outcome histograms, dispersion ellipses, the trajectory fan). matplotlib is imported
inside the functions only: launchjax itself never needs it.
"""

from __future__ import annotations

import pathlib

import numpy as np

__all__ = ["flight_plots", "montecarlo_plots", "PANELS", "MC_HISTOGRAMS"]

PANELS = (
    # (file stem, x channel, [(y channel, scale, label)], x label, title)
    (
        "altitude_downrange",
        "downrange_m",
        [("altitude_m", 1e-3, "altitude [km]")],
        "downrange [km]",
        "Trajectory",
    ),
    ("thrust", "time_s", [("thrust_n", 1e-3, "thrust [kN]")], "time [s]", "Thrust"),
    (
        "atmosphere",
        "time_s",
        [
            ("pressure_pa", 1e-3, "pressure [kPa]"),
            ("density_kg_m3", 1.0, "density [kg/m^3]"),
            ("temperature_k", 1.0, "temperature [K]"),
        ],
        "time [s]",
        "Atmosphere along the flight",
    ),
    (
        "qbar_mach",
        "time_s",
        [("qbar_pa", 1e-3, "dynamic pressure [kPa]"), ("mach", 1.0, "Mach")],
        "time [s]",
        "Dynamic pressure and Mach",
    ),
    (
        "incidence",
        "time_s",
        [
            ("alpha_rad", 180 / np.pi, "alpha [deg]"),
            ("beta_rad", 180 / np.pi, "beta [deg]"),
            ("qbar_alpha_pa_rad", 1e-3, "qbar alpha_t [kPa rad]"),
        ],
        "time [s]",
        "Incidence",
    ),
    (
        "attitude",
        "time_s",
        [
            ("pitch_rad", 180 / np.pi, "pitch [deg]"),
            ("yaw_rad", 180 / np.pi, "yaw [deg]"),
            ("roll_rad", 180 / np.pi, "roll [deg]"),
            ("flight_path_angle_rad", 180 / np.pi, "flight-path angle [deg]"),
        ],
        "time [s]",
        "Attitude w.r.t. NED",
    ),
    (
        "gimbal",
        "time_s",
        [
            ("gimbal_delta_rad", 180 / np.pi, "delta [deg]"),
            ("gimbal_pitch_rad", 180 / np.pi, "pitch gimbal [deg]"),
            ("gimbal_yaw_rad", 180 / np.pi, "yaw gimbal [deg]"),
        ],
        "time [s]",
        "Gimbal angles",
    ),
    ("mass", "time_s", [("mass_kg", 1e-3, "mass [t]")], "time [s]", "Mass"),
)
"""What `flight_plots` draws: one PNG per entry."""


def flight_plots(traj, outdir, prefix: str = "") -> list[pathlib.Path]:
    """Write the standard flight plots as PNG files under `outdir`; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = pathlib.Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    valid = np.asarray(traj.valid)
    ch = {k: np.asarray(v)[valid] for k, v in traj.channels().items()}
    paths = []
    for stem, xname, ys, xlabel, title in PANELS:
        fig, axes = plt.subplots(
            len(ys), 1, figsize=(7, 2.4 * len(ys) + 0.6), sharex=True, squeeze=False
        )
        xscale = 1e-3 if xname.endswith("_m") else 1.0
        for ax, (yname, scale, label) in zip(axes[:, 0], ys):
            ax.plot(ch[xname] * xscale, ch[yname] * scale)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
        axes[-1, 0].set_xlabel(xlabel)
        axes[0, 0].set_title(title)
        fig.tight_layout()
        path = outdir / f"{prefix}{stem}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


# --- Monte Carlo --------------------------------------------------------------------------

MC_HISTOGRAMS = (
    # (table column, scale from SI, axis label)
    ("max_qbar_pa", 1e-3, "max q-bar [kPa]"),
    ("max_qbar_alpha_pa_rad", 1e-3 * 180 / np.pi, "max q-bar alpha_t [kPa deg]"),
    ("cutoff_altitude_m", 1e-3, "cut-off altitude [km]"),
    ("cutoff_speed_inertial_m_s", 1.0, "cut-off inertial speed [m/s]"),
    ("cutoff_flight_path_angle_rad", 180 / np.pi, "cut-off flight-path angle [deg]"),
    ("impact_downrange_m", 1e-3, "impact downrange [km]"),
)
"""The outcome histograms of `montecarlo_plots`, one panel per column present with data."""


def montecarlo_plots(result, out_dir, prefix: str = "") -> list[pathlib.Path]:
    """Write the Monte Carlo plots of a `MonteCarloResult` as PNG files; returns their paths.

    Over the `ok` samples only (failed ones are in the fan alone):

    - ``outcome_histograms.png``: the `MC_HISTOGRAMS` columns, each with its mean and its
      0.135 % / 99.865 % percentiles (the Gaussian -3 / +3 sigma points) marked;
    - ``impact_ellipse.png``: impact points, east/north [km] of their mean, with the 3-sigma
      `stats.dispersion_ellipse` (sub-orbital flights);
    - ``cutoff_ellipse.png``: cut-off altitude [km] vs inertial speed [m/s], 3-sigma ellipse;
    - ``trajectory_fan.png``: altitude vs downrange [km] of every sample with histories,
      failed samples in another colour.

    A plot whose data is absent (no impact points for an orbit, no histories, all NaN, fewer
    than 3 samples for an ellipse) is skipped, not drawn empty.

    Args:
        result: a `MonteCarloResult` (from `MonteCarlo.run`, `.load` or `.from_columns`).
        out_dir: directory for the files (created).
        prefix: prepended to every file name.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = pathlib.Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table, ok = result.table, np.asarray(result.ok)
    drawers = {
        "outcome_histograms": lambda: _mc_histograms(plt, table, ok),
        "impact_ellipse": lambda: _mc_impact(plt, table, ok),
        "cutoff_ellipse": lambda: _mc_cutoff(plt, table, ok),
        "trajectory_fan": lambda: _mc_fan(plt, table, result.histories),
    }
    paths = []
    for stem, draw in drawers.items():
        fig = draw()
        if fig is None:
            continue
        fig.tight_layout()
        path = out_dir / f"{prefix}{stem}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths


def _ok_values(table, ok, column) -> np.ndarray:
    """The finite values of `column` over the ok samples (empty if the column is absent)."""
    if column not in table:
        return np.zeros(0)
    x = np.asarray(table[column].to_numpy(), dtype=float)
    return x[ok & np.isfinite(x)]


def _mc_histograms(plt, table, ok):
    from launchjax import stats

    panels = [(c, s, lab) for c, s, lab in MC_HISTOGRAMS if _ok_values(table, ok, c).size]
    if not panels:
        return None
    ncols = 2 if len(panels) > 1 else 1
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5 * ncols, 3 * nrows + 0.6), squeeze=False)
    for ax, (column, scale, label) in zip(axes.flat, panels):
        x = _ok_values(table, ok, column) * scale
        d = stats.describe(x)
        ax.hist(x, bins=min(50, max(5, int(np.sqrt(x.size)))), color="C0", alpha=0.7)
        ax.axvline(d["mean"], color="k", label=f"mean {d['mean']:.4g}")
        for q, style in (("p0.135", "--"), ("p99.865", ":")):
            ax.axvline(d[q], color="C3", ls=style, label=f"{q} {d[q]:.4g}")
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    for ax in list(axes.flat)[len(panels) :]:
        ax.set_visible(False)
    fig.suptitle(f"Monte Carlo outcomes ({int(ok.sum())} ok samples of {ok.size})")
    return fig


def _ellipse_figure(plt, x, y, ellipse, scale, labels, title):
    """Scatter of (x, y) (display units) with an ellipse fitted in SI, drawn scaled."""
    fig, ax = plt.subplots(figsize=(6.5, 5.5))
    ax.plot(x, y, ".", ms=3, alpha=0.6, label=f"{x.size} ok samples")
    pts = ellipse.points() * np.asarray(scale)
    ax.plot(
        pts[:, 0], pts[:, 1], "C3", label=f"3-sigma ellipse ({100 * ellipse.probability:.2f} %)"
    )
    cx, cy = ellipse.center * np.asarray(scale)
    ax.plot([cx], [cy], "C3+", ms=10)
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig


def _mc_impact(plt, table, ok):
    from launchjax import stats
    from launchjax.montecarlo_report import impact_offsets

    east, north, mask = impact_offsets(table, ok)
    if mask.sum() < 3:
        return None
    e = stats.dispersion_ellipse(east, north, mask=mask)
    a, b = e.semi_axes / 1e3
    title = f"Impact points: 3-sigma semi-axes {a:.3g} km x {b:.3g} km"
    fig = _ellipse_figure(
        plt,
        east[mask] / 1e3,
        north[mask] / 1e3,
        e,
        (1e-3, 1e-3),
        ("east of mean [km]", "north of mean [km]"),
        title,
    )
    fig.axes[0].set_aspect("equal", adjustable="datalim")
    return fig


def _mc_cutoff(plt, table, ok):
    from launchjax import stats

    cols = ("cutoff_altitude_m", "cutoff_speed_inertial_m_s")
    if not all(c in table for c in cols):
        return None
    h, v = (np.asarray(table[c].to_numpy(), dtype=float) for c in cols)
    mask = ok & np.isfinite(h) & np.isfinite(v)
    if mask.sum() < 3:
        return None
    e = stats.dispersion_ellipse(h, v, mask=mask)
    labels = ("cut-off altitude [km]", "cut-off inertial speed [m/s]")
    return _ellipse_figure(plt, h[mask] / 1e3, v[mask], e, (1e-3, 1.0), labels, "Cut-off state")


def _mc_fan(plt, table, histories):
    if not {"altitude_m", "downrange_m"} <= set(histories) or len(histories["index"]) == 0:
        return None
    status = dict(zip(table["index"].to_numpy().tolist(), table["status"].to_numpy().tolist()))
    alt, down = np.asarray(histories["altitude_m"]), np.asarray(histories["downrange_m"])
    failed = np.array([status.get(int(i), 0) != 0 for i in histories["index"]], dtype=bool)
    drawn = np.isfinite(alt).any(axis=1) & np.isfinite(down).any(axis=1)
    if not drawn.any():
        return None
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for bad, color, width, name in ((False, "C0", 0.6, "ok"), (True, "C3", 1.0, "failed")):
        rows = np.flatnonzero(drawn & (failed == bad))
        for j, k in enumerate(rows):
            label = f"{name} ({rows.size})" if j == 0 else None
            ax.plot(down[k] / 1e3, alt[k] / 1e3, color=color, lw=width, alpha=0.5, label=label)
    ax.set_xlabel("downrange [km]")
    ax.set_ylabel("altitude [km]")
    ax.set_title(f"Trajectory fan ({int(drawn.sum())} samples with histories)")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)
    return fig
