"""Flight summary: the numbers a GNC engineer reads first, from a `Trajectory`.

Peaks (max q, max q alpha_t) are refined between output samples by `Trajectory.peak`; the
rest are values at the events and at the end of the flight. Units in every key.
"""

from __future__ import annotations

import numpy as np

from launchjax.trajectory import peak_to_end

__all__ = ["summarize", "format_summary"]

_FINAL = (
    "time_s",
    "altitude_m",
    "downrange_m",
    "speed_earth_m_s",
    "speed_inertial_m_s",
    "flight_path_angle_rad",
    "heading_rad",
    "latitude_rad",
    "longitude_rad",
    "mach",
    "qbar_pa",
    "mass_kg",
)


def summarize(traj) -> dict:
    """A JSON-ready dict of the flight's key numbers (a single, unbatched trajectory).

    "final" is the state at the end of the flight (`Trajectory.end_channels`: a terminal
    event falls between output times), and the peaks include it (`Trajectory.peak`)."""
    ch = {k: np.asarray(v) for k, v in traj.channels().items()}
    end = {k: np.asarray(v) for k, v in traj.end_channels().items()}
    valid = np.asarray(traj.valid)

    def peak(name):  # `Trajectory.peak`, on the channels computed once above
        return (float(x) for x in peak_to_end(traj.ts, ch[name], valid, traj.t_final, end[name]))

    def largest(name):  # over the rows and the end (a flight that ended at t0 has no rows)
        return float(np.max(np.append(ch[name][valid], end[name])))

    t_q, q = peak("qbar_pa")
    t_qa, qa = peak("qbar_alpha_pa_rad")
    # Mach at the refined peak time: interpolated between the output rows around it.
    at_end = t_q == float(traj.t_final)
    mach_q = end["mach"] if at_end else np.interp(t_q, ch["time_s"], ch["mach"])
    return {
        "status": traj.status_name(),
        "t_final_s": float(traj.t_final),
        "solver_steps": int(traj.num_steps),
        "max_q": {"t_s": t_q, "qbar_pa": q, "mach": float(mach_q)},
        "max_q_alpha": {"t_s": t_qa, "qbar_alpha_pa_rad": qa},
        "max_alpha_total_rad": largest("alpha_total_rad"),
        "max_gimbal_delta_rad": largest("gimbal_delta_rad"),
        "events": {
            name: {"occurred": bool(rec.occurred), "t_s": float(rec.t)}
            for name, rec in sorted(
                traj.events.items(), key=lambda kv: (not bool(kv[1].occurred), float(kv[1].t))
            )
        },
        "final": {k: float(end[k]) for k in _FINAL},
    }


def format_summary(s: dict) -> str:
    """The summary as aligned text lines (degrees and km where engineers read them)."""
    deg = 180.0 / np.pi
    f = s["final"]
    lines = [
        f"status        {s['status']}  (t_final {s['t_final_s']:.3f} s, {s['solver_steps']} steps)",
    ]
    for name, ev in s["events"].items():
        when = f"t = {ev['t_s']:.4f} s" if ev["occurred"] else "did not occur"
        lines.append(f"event         {name:16s} {when}")
    lines += [
        f"max q         {s['max_q']['qbar_pa'] / 1e3:.3f} kPa at t = {s['max_q']['t_s']:.2f} s"
        f" (Mach {s['max_q']['mach']:.2f})",
        f"max q alpha   {s['max_q_alpha']['qbar_alpha_pa_rad'] * deg / 1e3:.3f} kPa deg at"
        f" t = {s['max_q_alpha']['t_s']:.2f} s",
        f"max alpha_t   {s['max_alpha_total_rad'] * deg:.3f} deg;"
        f" max gimbal delta {s['max_gimbal_delta_rad'] * deg:.3f} deg",
        f"final         t = {f['time_s']:.2f} s: altitude {f['altitude_m'] / 1e3:.3f} km,"
        f" downrange {f['downrange_m'] / 1e3:.3f} km",
        f"              speed {f['speed_earth_m_s']:.2f} m/s (inertial"
        f" {f['speed_inertial_m_s']:.2f}), flight-path angle {f['flight_path_angle_rad'] * deg:.3f}"
        f" deg, heading {f['heading_rad'] * deg:.2f} deg",
        f"              Mach {f['mach']:.3f}, q {f['qbar_pa']:.1f} Pa, mass {f['mass_kg']:.1f} kg,"
        f" lat {f['latitude_rad'] * deg:.5f} deg, lon {f['longitude_rad'] * deg:.5f} deg",
    ]
    return "\n".join(lines)
