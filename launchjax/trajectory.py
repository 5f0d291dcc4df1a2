"""`Trajectory`: the result of a flight, and derived quantities recomputed from saved states.

Nothing is appended during integration: every derived channel is a pure function of the saved
times and states (the vector field's own `evaluate`, vmapped over time), so it is exactly what
the integrator saw. Channel names carry their unit as a suffix (`altitude_m`, `mach`,
`qbar_pa`, `alpha_rad`, ...).

Attitude is given as 3-2-1 Euler angles (yaw psi, pitch theta, roll phi; seed eqs. (6)-(8),
`quaternion.euler321_from_quat`) of the body axes relative to two frames:

- `yaw_rad`, `pitch_rad`, `roll_rad`: the local North-East-Down axes under the vehicle
  (aerospace convention; the NESC check cases'). On the pad (`launch_site`): (A, 90 deg, 0)
  for the launch azimuth A.
- `yaw_site_rad`, `pitch_site_rad`, `roll_site_rad`: the launch site's Up-East-North (EG)
  axes, fixed to the Earth at the first output row, as C_gb = C_ge(site) C_ei(t) C_ib(t):
  the launch site when the output times start at the flight's start (the default, and
  every scenario's grid); `downrange_m` is measured from the same point. The first
  rotation is about North, the second about the East axis so turned, the third about the
  body x axis. On the pad the body x axis is Up, so (0, 0, -A); an eastward ascent
  (A = 90 deg) pitching over in its plane has yaw_site = its tilt from the vertical towards
  East (pitch_site = 0, roll_site = -90 deg). Unlike the NED angles these do not turn with
  the local vertical along the flight.

Every channel has finite derivatives where the vehicle is at rest (the norms are
`numerics.safe_norm`).
"""

from __future__ import annotations

import enum

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from launchjax import programs
from launchjax import quaternion as quat
from launchjax.dynamics import Diagnostics, FlightState, diagnostics
from launchjax.numerics import safe_atan2, safe_norm
from launchjax.tvc import delta_kappa_from_pitch_yaw

__all__ = ["FlightStatus", "Trajectory", "channels"]


class FlightStatus(enum.IntEnum):
    """Per-flight status code (an int array under vmap)."""

    ok = 0  # reached t1
    event = 1  # ended by a terminal event
    max_steps = 2  # the solver hit max_steps
    solver_failed = 3  # any other solver failure (step size, root finding, ...)
    nonfinite = 4  # NaN or infinity in the state


class Trajectory(eqx.Module):
    """A flight: saved times and states, events, status, and the models that produced it.

    Attributes:
        ts: output times [s], (n,).
        ys: `FlightState` with leading axis n.
        phases: (n,) flight-sequence phase of each saved state (0 for single-phase vehicles).
        valid: (n,) True where the flight had reached ts (False after a terminal event).
        t_final, y_final: time [s] and state at the end of the flight.
        events: name -> `EventRecord` (occurred, t, state).
        status: `FlightStatus` code.
        num_steps: accepted + rejected solver steps.
        vehicle, env: the models (for derived quantities).
    """

    ts: Float[Array, " n"]
    ys: FlightState
    phases: Int[Array, " n"]
    valid: Bool[Array, " n"]
    t_final: Float[Array, ""]
    y_final: FlightState
    events: dict
    status: Int[Array, ""]
    num_steps: Int[Array, ""]
    vehicle: object
    env: object

    @property
    def ok(self) -> Bool[Array, ""]:
        """True when the flight reached t1 or ended by a terminal event."""
        return (self.status == FlightStatus.ok) | (self.status == FlightStatus.event)

    def status_name(self) -> str:
        """The status as a word (concrete, unbatched trajectories only)."""
        return FlightStatus(int(self.status)).name

    def diagnostics(self) -> Diagnostics:
        """All vector-field intermediates at the saved times (leading axis n)."""
        return diagnostics(self.ts, self.ys, self.vehicle, self.env, self.phases)

    def channels(self) -> dict[str, Array]:
        """Derived channels at the saved times: name (with unit suffix) -> (n,) array.

        Compiled once per trajectory structure, and its lowered program stored while the
        compilation cache is on (`launchjax.programs`)."""
        return programs.call("channels", _channels, _channels_jit, self)

    def end_channels(self) -> dict[str, Array]:
        """The channels at the end of the flight (t_final, y_final): name -> scalar.

        A terminal event (ground impact, apogee, orbit insertion) ends a flight between two
        output times; the last valid output row can be up to one output step before it.
        Downrange is from the first output point, as in `channels`."""
        return programs.call("end_channels", _end_channels, _end_channels_jit, self)

    def peak(self, channel: str) -> tuple[Array, Array]:
        """(time [s], value) of the maximum of a channel over the flight.

        The sample maximum over the valid output times, refined by the parabola through it
        and its two neighbours (exact for a locally quadratic peak; the sample itself at the
        ends of the record), or the value at the end of the flight (`end_channels`) where
        that is larger: e.g. q-bar still rising at a ground impact between output times.
        """
        return peak_to_end(
            self.ts,
            self.channels()[channel],
            self.valid,
            self.t_final,
            self.end_channels()[channel],
        )

    def to_csv(self, path, only_valid: bool = True) -> None:
        """Write `channels()` as CSV with unit-suffixed column names (pandas.read_csv)."""
        data = {k: np.asarray(v) for k, v in self.channels().items()}
        keep = np.asarray(self.valid) if only_valid else np.ones(len(self.ts), bool)
        names = list(data)
        table = np.column_stack([data[k][keep] for k in names])
        np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.12g")

    def to_netcdf(self, path) -> None:
        """Write `channels()` as NetCDF-3: one dimension `time_s`, whose variable of that
        name is its coordinate (xarray.open_dataset: `ds.sel(time_s=10.0)`); each channel
        carries its unit suffix in its name."""
        from scipy.io import netcdf_file

        data = {k: np.asarray(v, dtype=float) for k, v in self.channels().items()}
        with netcdf_file(path, "w") as f:
            f.createDimension("time_s", len(self.ts))
            for k, v in data.items():
                var = f.createVariable(k, "d", ("time_s",))
                var[:] = v
            f.variables["time_s"].units = "s"
            valid = f.createVariable("valid", "i", ("time_s",))
            valid[:] = np.asarray(self.valid, dtype=np.int32)
            f.status = FlightStatus(int(self.status)).name


def _channels(traj: Trajectory) -> dict[str, Array]:
    return channels(traj.ts, traj.ys, traj.diagnostics(), traj.env)


_channels_jit = eqx.filter_jit(_channels)


def with_rows(ts, ys: FlightState, phases, rows) -> tuple:
    """(ts, ys, phases) with `rows`, a sequence of (t, state, phase), appended."""
    ts = jnp.concatenate([ts, jnp.stack([t for t, _, _ in rows])])
    ys = jax.tree.map(
        lambda a, *b: jnp.concatenate([a, jnp.stack(b)]), ys, *[y for _, y, _ in rows]
    )
    phases = jnp.concatenate([phases, jnp.stack([jnp.asarray(p) for _, _, p in rows])])
    return ts, ys, phases


def _end_channels(traj: Trajectory) -> dict[str, Array]:
    # The end state after the first output row, the one every channel but downrange ignores
    # (downrange is from it): two rows evaluated, not the whole grid. Its phase is the last
    # row's (the rows after a terminal event hold the end state).
    first = jax.tree.map(lambda a: a[:1], traj.ys)
    ts, ys, phases = with_rows(
        traj.ts[:1], first, traj.phases[:1], [(traj.t_final, traj.y_final, traj.phases[-1])]
    )
    ch = channels(ts, ys, diagnostics(ts, ys, traj.vehicle, traj.env, phases), traj.env)
    return {k: v[-1] for k, v in ch.items()}


_end_channels_jit = eqx.filter_jit(_end_channels)


def channels(ts, ys: FlightState, diag: Diagnostics, env) -> dict[str, Array]:
    """Named output channels from saved states and their diagnostics (leading axis n)."""
    v_ned = jnp.einsum("nij,nj->ni", diag.dcm_ne, diag.v_e)
    c_ei = jax.vmap(env.dcm_ei)(ts)
    c_nb = diag.dcm_ne @ c_ei @ diag.dcm_ib
    psi, theta, phi = quat.euler321_from_quat(quat.quat_from_dcm(c_nb))
    # The launch site's Up-East-North (EG) frame: fixed to the Earth at the first row.
    # (The first row's C_ne, its rows turned into Up = -Down, East, North: C_gn C_ne.)
    c_ne0 = diag.dcm_ne[0]
    c_ge0 = jnp.stack([-c_ne0[2], c_ne0[1], c_ne0[0]])
    psi_g, theta_g, phi_g = quat.euler321_from_quat(quat.quat_from_dcm(c_ge0 @ c_ei @ diag.dcm_ib))
    air, atm = diag.air, diag.atmosphere
    out = {"time_s": ts}
    for axis, k in zip("xyz", range(3)):
        out[f"r_eci_{axis}_m"] = ys.r_i[:, k]
    for axis, k in zip("xyz", range(3)):
        out[f"v_eci_{axis}_m_s"] = ys.v_i[:, k]
    for axis, k in zip("xyz", range(3)):
        out[f"r_ecef_{axis}_m"] = diag.r_e[:, k]
    for axis, k in zip("ned", range(3)):
        out[f"v_{axis}_m_s"] = v_ned[:, k]
    out |= {
        "altitude_m": diag.altitude,
        "latitude_rad": diag.latitude,
        "longitude_rad": diag.longitude,
        "speed_earth_m_s": safe_norm(diag.v_e, axis=-1),
        "speed_inertial_m_s": safe_norm(ys.v_i, axis=-1),
        "gravity_m_s2": safe_norm(diag.gravity_i, axis=-1),
        "yaw_rad": psi,
        "pitch_rad": theta,
        "roll_rad": phi,
        "yaw_site_rad": psi_g,
        "pitch_site_rad": theta_g,
        "roll_site_rad": phi_g,
        "p_rad_s": ys.w_b[:, 0],
        "q_rad_s": ys.w_b[:, 1],
        "r_rad_s": ys.w_b[:, 2],
        "mass_kg": ys.m,
        "density_kg_m3": atm.density,
        "pressure_pa": atm.pressure,
        "temperature_k": atm.temperature,
        "speed_of_sound_m_s": atm.speed_of_sound,
        "mach": air.mach,
        "qbar_pa": air.qbar,
        "airspeed_m_s": air.airspeed,
        "alpha_rad": air.alpha,
        "beta_rad": air.beta,
        "alpha_total_rad": air.alpha_total,
    }
    loads = diag.loads
    for name, vec in (("aero_force", loads.aero_force_b), ("aero_moment", loads.aero_moment_b)):
        unit = "n" if name == "aero_force" else "n_m"
        for axis, k in zip("xyz", range(3)):
            out[f"{name}_b{axis}_{unit}"] = vec[:, k]
    horizontal = jnp.hypot(v_ned[:, 0], v_ned[:, 1])
    delta, kappa = delta_kappa_from_pitch_yaw(loads.gimbal[:, 0], loads.gimbal[:, 1])
    out |= {
        "flight_path_angle_rad": safe_atan2(-v_ned[:, 2], horizontal),
        "heading_rad": safe_atan2(v_ned[:, 1], v_ned[:, 0]),
        "downrange_m": downrange(diag.latitude, diag.longitude, env),
        "thrust_n": safe_norm(loads.thrust_b, axis=-1),
        "gimbal_pitch_rad": loads.gimbal[:, 0],
        "gimbal_yaw_rad": loads.gimbal[:, 1],
        "gimbal_delta_rad": delta,
        "gimbal_kappa_rad": kappa,
        "qbar_alpha_pa_rad": air.qbar * air.alpha_total,
        "phase": diag.phase,
    }
    return out


def downrange(latitude, longitude, env) -> Array:
    """Surface distance [m] of each point from the first (see `surface_distance`)."""
    return env.shape.surface_distance(latitude[0], longitude[0], latitude, longitude)


@jax.jit
def peak_to_end(ts, values, valid, t_end, value_end) -> tuple[Array, Array]:
    """`peak` over the valid samples, or (t_end, value_end) where that is larger or there is
    no valid sample (a flight that ended at its start)."""
    t_peak, y_peak = peak(ts, values, valid)
    end = (value_end > y_peak) | ~jnp.any(valid)
    return jnp.where(end, t_end, t_peak), jnp.where(end, value_end, y_peak)


@jax.jit  # one program when called eagerly (`summarize`), not one per operation
def peak(ts, values, valid) -> tuple[Array, Array]:
    """Parabolic-refined maximum of values(ts) over the valid samples (see `Trajectory.peak`)."""
    masked = jnp.where(valid, values, -jnp.inf)
    k = jnp.argmax(masked)
    n = ts.shape[0]
    inner = (
        (k > 0) & (k < n - 1) & valid[jnp.clip(k - 1, 0, n - 1)] & valid[jnp.clip(k + 1, 0, n - 1)]
    )
    km, kp = jnp.clip(k - 1, 0, n - 1), jnp.clip(k + 1, 0, n - 1)
    t0, t1, t2 = ts[km], ts[k], ts[kp]
    y0, y1, y2 = values[km], values[k], values[kp]
    # Vertex of the parabola through the three points (non-uniform spacing allowed).
    d01, d12 = (
        (y1 - y0) / jnp.where(t1 > t0, t1 - t0, 1.0),
        (y2 - y1) / jnp.where(t2 > t1, t2 - t1, 1.0),
    )
    curv = (d12 - d01) / jnp.where(t2 > t0, t2 - t0, 1.0)
    ok = inner & (curv < 0)
    safe = jnp.where(ok, curv, -1.0)
    t_peak = 0.5 * (t0 + t1) - d01 / (2.0 * safe)
    t_peak = jnp.clip(t_peak, t0, t2)
    y_peak = y1 + d01 * (t_peak - t0) + curv * (t_peak - t0) * (t_peak - t1) - d01 * (t1 - t0)
    return jnp.where(ok, t_peak, t1), jnp.where(ok, y_peak, y1)
