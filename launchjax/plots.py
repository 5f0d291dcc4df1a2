"""The plots a GNC engineer looks at first, from a `Trajectory` (matplotlib, optional extra).

matplotlib is imported inside the functions only: launchjax itself never needs it.
"""

from __future__ import annotations

import pathlib

import numpy as np

__all__ = ["flight_plots", "PANELS"]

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
