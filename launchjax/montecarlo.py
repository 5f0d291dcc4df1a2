"""Monte Carlo dispersions at scale: one compiled program over fixed-shape chunks.

    mc = MonteCarlo.from_scenario(load_scenario("falcon9_ft.toml"), dispersions)
    result = mc.run(10_000, out="mc_out", chunk=256)      # resumable: run again with resume
    result.table                                          # pandas: one row per sample
    result.statistics(), result.ellipse("impact_longitude_rad", "impact_latitude_rad")

What a sample is: `FlightModel` (vehicle, environment, launch site or initial state, initial
attitude error, events) with a `DispersionSet` applied for (seed, global index) -- a pure
function of the two (see `dispersions`) -- then rebuilt consistently (`FlightModel.build`:
the launch-plane normal of the guidance follows a dispersed azimuth, the mass-properties
interpolation follows dispersed masses, the tower-clear event follows the site), flown by
`simulate` with `throw=False`, and reduced to per-sample summaries in the same program.

Status per sample (`SampleStatus`): the solver's (max_steps, solver_failed, nonfinite) first,
then the flight's (ground impact for launch vehicles, excessive alpha above a q-bar floor,
excessive q-alpha); a sample whose dispersed start mass is not positive is not flown
(invalid_start). Summaries of any sample that is not `ok` are kept in the table with its
status but excluded from the statistics; a failed sample never changes the others (each
sample's solve is independent, flown one after another in the chunk's program or, with
``batching="vmap"``, in lockstep).

Output (with `out=`): ``samples/chunk-NNNNNN.parquet`` (one row per sample: index, status,
summaries, draws as ``disp.<name>``), ``histories/chunk-NNNNNN.nc`` (NetCDF-3, chosen channels
on the output grid, for the samples with index < `history_samples`), and ``manifest.json``
(configuration and its hash, seed, versions, machine, completed chunks). Files are written to
a temporary name and renamed, the manifest last, so a killed run loses at most the chunk in
flight; `resume=True` skips the chunks the manifest lists and gives exactly the results of an
uninterrupted run. Memory is bounded by the chunk: nothing but the current chunk is held.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import os
import pathlib
import platform
import sys
import time
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from launchjax import orbit, programs
from launchjax import quaternion as quat
from launchjax.dispersions import DispersionError, DispersionSet
from launchjax.dynamics import FlightState, diagnostics
from launchjax.environment import EllipsoidEarth, Environment
from launchjax.events import IncidenceLimit
from launchjax.guidance import AbstractGuidance
from launchjax.launch_site import LaunchSite
from launchjax.launch_vehicle import LaunchVehicle
from launchjax.massprops import LinearMassProperties
from launchjax.numerics import check_option, output_grid, safe_atan2, safe_norm
from launchjax.simulate import STEP_CONTROLS, Tolerance, simulate
from launchjax.trajectory import FlightStatus, channels, peak_to_end, with_rows
from launchjax.vehicle import RigidBody

__all__ = [
    "FlightModel",
    "Limits",
    "SampleStatus",
    "MonteCarlo",
    "MonteCarloResult",
    "flight_summary",
]

FORMAT = "launchjax-montecarlo/1"


class SampleStatus(enum.IntEnum):
    """Per-sample outcome; only `ok` samples enter the statistics."""

    ok = 0
    max_steps = 1  # the solver hit max_steps (and the rows flown show no exceedance, 5 or 6)
    solver_failed = 2  # another solver failure
    nonfinite = 3  # NaN/inf in the state or in a dispersed model number
    ground_impact = 4  # hit the ground (a failure for launch vehicles)
    excessive_alpha = 5  # alpha_t above Limits.max_alpha while q-bar >= Limits.alpha_qbar_floor
    excessive_qbar_alpha = 6  # q-bar alpha_t above Limits.max_qbar_alpha
    invalid_start = 7  # a start mass <= 0 (a dispersion beyond the physical): not flown


@dataclasses.dataclass(frozen=True)
class Limits:
    """Flight checks that mark a sample failed (None: no check).

    Args:
        max_alpha: total angle of attack [rad], checked where q-bar >= alpha_qbar_floor.
        alpha_qbar_floor: q-bar [Pa] above which alpha_t is meaningful (on the pad and in
            near-vacuum alpha_t is ill-defined and harmless); also the floor of the
            reported `max_alpha_rad`, which for launch vehicles covers powered flight only
            (a spent stage has no control authority).
        max_qbar_alpha: q-bar alpha_t [Pa rad] (structural load indicator).
        ground_impact_fails: a ground impact marks the sample failed (None: for a
            `LaunchVehicle`, not for other vehicles, e.g. a rail-launched `Rocket`, whose
            flight to the ground is a landing dispersion).
        stop_on_alpha: with max_alpha, end a flight when alpha_t exceeds it while q-bar is
            above alpha_qbar_floor (`events.IncidenceLimit`) rather than flying the tumble
            out: a chunk runs as long as its slowest sample, and a tumbling one is the
            slowest. The status is the same either way (a flight that starts beyond both has
            no crossing and is flown out, then flagged by its output times; one flown on that
            runs out of steps is flagged by what it flew before, not `max_steps`).
    """

    max_alpha: float | None = None
    alpha_qbar_floor: float = 5000.0
    max_qbar_alpha: float | None = None
    ground_impact_fails: bool | None = None
    stop_on_alpha: bool = True

    def __post_init__(self):
        for name in ("max_alpha", "max_qbar_alpha"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"Limits.{name} must be > 0 (or None), got {v}")
        if not (np.isfinite(self.alpha_qbar_floor) and self.alpha_qbar_floor >= 0):
            raise ValueError(f"Limits.alpha_qbar_floor must be >= 0, got {self.alpha_qbar_floor}")


# --- the dispersed model ------------------------------------------------------------------


class FlightModel(eqx.Module):
    """Everything a dispersion may change, and how a consistent flight is rebuilt from it.

    Attributes:
        vehicle, env: the vehicle and environment.
        site: launch site (launch vehicles), or None with `y0` given.
        y0: initial state (when there is no site).
        attitude_error: initial (yaw, pitch, roll) error [rad], 3-2-1, of the body w.r.t.
            its nominal attitude (pad alignment error).
        events: the events to detect.
        t0: start time [s].
    """

    vehicle: object
    env: Environment
    site: LaunchSite | None
    y0: FlightState | None
    attitude_error: jax.Array
    events: tuple
    t0: float = eqx.field(static=True, default=0.0)

    def __init__(self, vehicle, env, site=None, y0=None, events=(), t0=0.0, attitude_error=None):
        if (site is None) == (y0 is None):
            raise ValueError("FlightModel needs exactly one of site (launch vehicles) or y0")
        self.vehicle, self.env, self.site, self.y0 = vehicle, env, site, y0
        self.events, self.t0 = tuple(events), float(t0)
        self.attitude_error = (
            jnp.zeros(3) if attitude_error is None else jnp.asarray(attitude_error, dtype=float)
        )

    @classmethod
    def from_scenario(cls, scenario) -> FlightModel:
        """The model of a `Scenario` (its site when it has one, else its initial state)."""
        site = getattr(scenario, "site", None)
        return cls(
            scenario.vehicle,
            scenario.env,
            site=site,
            y0=None if site is not None else scenario.y0,
            events=scenario.events,
            t0=scenario.t0,
        )

    def unread_paths(self) -> dict[str, str]:
        """Leaves that a dispersion may name but `build` never reads: path -> what to
        disperse instead. A rigid body flown from a given initial state starts with that
        state's mass (its `mass` only makes an initial state): dispersing it changed nothing."""
        if self.site is None and isinstance(self.vehicle, RigidBody):
            return {"vehicle.mass": "y0.m, the initial state's mass"}
        return {}

    def build(self):
        """(vehicle, env, y0, events) made consistent after dispersion."""
        vehicle, events = self.vehicle, self.events
        if self.site is not None:
            normal = self.site.plane_normal_i(self.env, self.t0)
            guides = _guidances(vehicle)
            if guides:
                vehicle = eqx.tree_at(
                    lambda v: [g.plane_normal_i for g in _guidances(v)],
                    vehicle,
                    [normal] * len(guides),
                )
            if isinstance(vehicle, LaunchVehicle):
                vehicle = _sync_mass_properties(vehicle)
            y0 = self.site.initial_state(self.env, vehicle, self.t0)
            tower = self.site.tower_clear()
            events = tuple(tower if e.name == tower.name else e for e in events)
        else:
            y0 = self.y0
        q_err = quat.quat_from_euler321(*self.attitude_error)
        y0 = eqx.tree_at(lambda y: y.q_ib, y0, quat.qmul(y0.q_ib, q_err))
        return vehicle, self.env, y0, events


def _powered_phases(vehicle) -> tuple[int, ...] | None:
    """The burn phases of a launch vehicle (where incidence is controlled); None: all."""
    if isinstance(vehicle, LaunchVehicle):
        return tuple(range(1, vehicle.n_phases, 2))
    return None


def _guidances(tree):
    is_guidance = lambda x: isinstance(x, AbstractGuidance)  # noqa: E731
    found = jax.tree.leaves(tree, is_leaf=is_guidance)
    return [g for g in found if is_guidance(g) and "plane_normal_i" in _field_names(g)]


def _field_names(obj):
    return {f.name for f in dataclasses.fields(obj)}


def _sync_mass_properties(vehicle: LaunchVehicle) -> LaunchVehicle:
    """Linear mass properties re-anchored to the (dispersed) stack masses: CG and inertia
    then follow the fill fraction between the dispersed burnout and ignition masses."""
    for k, stage in enumerate(vehicle.stages):
        if isinstance(stage.massprops, LinearMassProperties):
            vehicle = eqx.tree_at(
                lambda v, k=k: (v.stages[k].massprops.m_empty, v.stages[k].massprops.m_full),
                vehicle,
                (vehicle.burnout_mass(k), vehicle.stack_mass(k)),
            )
    return vehicle


# --- per-flight summary -------------------------------------------------------------------


def _cutoff_event(vehicle, events) -> str | None:
    names = [e.name for e in events]
    if "orbit_insertion" in names:
        return "orbit_insertion"
    if isinstance(vehicle, LaunchVehicle):
        return f"burnout_{len(vehicle.stages)}"
    return None


def _cutoff(traj, model: FlightModel):
    """(occurred, t, state) of the cut-off: orbit insertion, last burnout, or the end."""
    name = _cutoff_event(traj.vehicle, model.events)
    if name is not None and name in traj.events:
        rec = traj.events[name]
        return rec.occurred, rec.t, rec.state
    return jnp.asarray(True), traj.t_final, traj.y_final


def summary_channels(traj, model: FlightModel) -> tuple[dict, dict, dict]:
    """(channels at the output times, at the cut-off, at the end of the flight) from one
    evaluation.

    The cut-off and end states are appended to the output grid so that the diagnostics and
    channels are traced (and differentiated) once; their downrange is from the first output
    point.
    """
    _, t_c, y_c = _cutoff(traj, model)
    last_phase = traj.phases[-1]
    ts, ys, phases = with_rows(
        traj.ts,
        traj.ys,
        traj.phases,
        [(t_c, y_c, last_phase), (traj.t_final, traj.y_final, last_phase)],
    )
    ch = channels(ts, ys, diagnostics(ts, ys, traj.vehicle, traj.env, phases), traj.env)
    return (
        {k: v[:-2] for k, v in ch.items()},
        {k: v[-2] for k, v in ch.items()},
        {k: v[-1] for k, v in ch.items()},
    )


def flight_summary(
    traj, model: FlightModel, limits: Limits = Limits(), ch=None, ch_cutoff=None, ch_end=None
) -> dict:
    """Per-flight scalars (traceable; vmap it): status, peaks, cut-off state, orbit, IIP.

    Peaks are over the valid output times, refined by `trajectory.peak`, and the end of the
    flight (`trajectory.peak_to_end`). The cut-off is the orbit-insertion event if the flight
    has one, else the last stage's burnout, else the end of the flight; the final values
    are at the end of the flight (a terminal event falls between output times); quantities
    that do not apply are NaN (e.g. the impact point of an orbit). `ch`, `ch_cutoff`,
    `ch_end`: the channels of `summary_channels`, if the caller has them.
    """
    vehicle, env = traj.vehicle, traj.env
    if ch is None or ch_cutoff is None or ch_end is None:
        ch, ch_cutoff, ch_end = summary_channels(traj, model)
    valid = traj.valid
    t_q, q = peak_to_end(traj.ts, ch["qbar_pa"], valid, traj.t_final, ch_end["qbar_pa"])
    # Mach at the refined peak time: interpolated between the output rows around it.
    mach_q = jnp.where(t_q == traj.t_final, ch_end["mach"], jnp.interp(t_q, traj.ts, ch["mach"]))
    t_qa, qa = peak_to_end(
        traj.ts, ch["qbar_alpha_pa_rad"], valid, traj.t_final, ch_end["qbar_alpha_pa_rad"]
    )
    alpha_on = valid & (ch["qbar_pa"] >= limits.alpha_qbar_floor)
    powered = _powered_phases(vehicle)
    if powered is not None:  # incidence is controlled (and checked) in powered flight
        alpha_on = alpha_on & jnp.isin(traj.phases, jnp.asarray(powered))
    # The end of the flight too (a terminal event falls between output times; a flight
    # stopped by its incidence limit ends at it).
    end_on = ch_end["qbar_pa"] >= limits.alpha_qbar_floor
    if powered is not None:
        end_on = end_on & jnp.isin(traj.phases[-1], jnp.asarray(powered))
    max_alpha = jnp.maximum(
        jnp.max(jnp.where(alpha_on, ch["alpha_total_rad"], 0.0)),
        jnp.where(end_on, ch_end["alpha_total_rad"], 0.0),
    )
    max_gimbal = jnp.maximum(
        jnp.max(jnp.where(valid, ch["gimbal_delta_rad"], 0.0)), ch_end["gimbal_delta_rad"]
    )

    occurred, t_c, y_c = _cutoff(traj, model)
    c2 = ch_cutoff
    nan = jnp.nan

    def at_cutoff(x):
        return jnp.where(occurred, x, nan)

    out = {
        "t_final_s": traj.t_final,
        "solver_steps": traj.num_steps.astype(float),
        "max_qbar_pa": q,
        "max_qbar_time_s": t_q,
        "max_qbar_mach": mach_q,
        "max_qbar_alpha_pa_rad": qa,
        "max_qbar_alpha_time_s": t_qa,
        "max_alpha_rad": max_alpha,
        "max_gimbal_rad": max_gimbal,
        "cutoff_time_s": at_cutoff(t_c),
        "cutoff_altitude_m": at_cutoff(c2["altitude_m"]),
        "cutoff_speed_inertial_m_s": at_cutoff(c2["speed_inertial_m_s"]),
        "cutoff_speed_earth_m_s": at_cutoff(c2["speed_earth_m_s"]),
        "cutoff_flight_path_angle_rad": at_cutoff(c2["flight_path_angle_rad"]),
        "cutoff_heading_rad": at_cutoff(c2["heading_rad"]),
        "cutoff_downrange_m": at_cutoff(c2["downrange_m"]),
        "cutoff_latitude_rad": at_cutoff(c2["latitude_rad"]),
        "cutoff_longitude_rad": at_cutoff(c2["longitude_rad"]),
        "cutoff_mass_kg": at_cutoff(y_c.m),
    }
    for key in ("altitude_m", "downrange_m", "speed_earth_m_s", "mass_kg"):
        out[f"final_{key}"] = ch_end[key]
    for ev_name, rec in traj.events.items():
        out[f"event.{ev_name}_s"] = jnp.where(rec.occurred, rec.t, nan)

    mu = getattr(env.gravity, "mu", None)
    if mu is not None and isinstance(env.shape, EllipsoidEarth):
        r_i, v_i = y_c.r_i, y_c.v_i
        el = orbit.elements(r_i, v_i, mu)
        a_eq = env.shape.ellipsoid.a
        # atan2(r . v, |r x v|) = asin(r . v / (|r| |v|)), with finite derivatives at rest
        # and straight up (where asin's is infinite).
        out["cutoff_flight_path_angle_inertial_rad"] = at_cutoff(
            safe_atan2(jnp.dot(r_i, v_i), safe_norm(jnp.cross(r_i, v_i)))
        )
        out["orbit_semi_major_axis_m"] = at_cutoff(el["semi_major_axis_m"])
        out["orbit_eccentricity"] = at_cutoff(el["eccentricity"])
        out["orbit_inclination_rad"] = at_cutoff(el["inclination_rad"])
        out["orbit_perigee_altitude_m"] = at_cutoff(el["perigee_radius_m"] - a_eq)
        out["orbit_apogee_altitude_m"] = at_cutoff(el["apogee_radius_m"] - a_eq)
        lat0, lon0 = ch["latitude_rad"][0], ch["longitude_rad"][0]
        # Impact sphere: the geocentric radius of the ellipsoid below the first point.
        radius = jnp.linalg.norm(env.shape.ecef(lat0, lon0, 0.0))
        grounded = (
            traj.events["ground_impact"].occurred if "ground_impact" in traj.events else False
        )
        # A flight that ended on the ground sits on the impact sphere, where the conic's
        # crossing is degenerate: its impact point is the event's (below), and the IIP is
        # evaluated on a smaller sphere only to keep its derivatives finite.
        iip = orbit.impact_point(r_i, v_i, t_c, mu, jnp.where(grounded, 0.5 * radius, radius), env)
        hits = occurred & iip["impacts"]
        t_imp, lat_imp, lon_imp = iip["time_s"], iip["latitude_rad"], iip["longitude_rad"]
        if "ground_impact" in traj.events:
            # A flight that hit the ground: its impact point is where it did.
            rec = traj.events["ground_impact"]
            lat_g, lon_g, _ = env.geodetic(rec.t, rec.state.r_i)
            hits = hits | rec.occurred
            t_imp = jnp.where(rec.occurred, rec.t, t_imp)
            lat_imp = jnp.where(rec.occurred, lat_g, lat_imp)
            lon_imp = jnp.where(rec.occurred, lon_g, lon_imp)
        out["impact_time_s"] = jnp.where(hits, t_imp, nan)
        out["impact_latitude_rad"] = jnp.where(hits, lat_imp, nan)
        out["impact_longitude_rad"] = jnp.where(hits, lon_imp, nan)
        safe_lat = jnp.where(hits, lat_imp, lat0)
        safe_lon = jnp.where(hits, lon_imp, lon0)
        out["impact_downrange_m"] = jnp.where(
            hits, env.shape.surface_distance(lat0, lon0, safe_lat, safe_lon), nan
        )

    out["status"] = _sample_status(traj, model, limits, max_alpha, qa).astype(float)
    return out


def _sample_status(traj, model, limits, max_alpha, max_qa):
    s = traj.status
    code = jnp.where(
        s == FlightStatus.max_steps,
        SampleStatus.max_steps,
        jnp.where(
            s == FlightStatus.solver_failed,
            SampleStatus.solver_failed,
            jnp.where(s == FlightStatus.nonfinite, SampleStatus.nonfinite, SampleStatus.ok),
        ),
    )
    impact_fails = limits.ground_impact_fails
    if impact_fails is None:
        impact_fails = isinstance(model.vehicle, LaunchVehicle)
    if impact_fails and "ground_impact" in traj.events:
        hit = traj.events["ground_impact"].occurred
        code = jnp.where((code == 0) & hit, SampleStatus.ground_impact, code)
    if "loss_of_control" in traj.events:
        lost = traj.events["loss_of_control"].occurred
        code = jnp.where((code == 0) & lost, SampleStatus.excessive_alpha, code)
    # A flight that ran out of steps is flagged by what its flown part already shows: a
    # lost sample flown on (stop_on_alpha off) tumbles until max_steps, and the loss of
    # control, not the step limit, is its outcome, as with the stop.
    open_ = (code == SampleStatus.ok) | (code == SampleStatus.max_steps)
    if limits.max_alpha is not None:
        exceeded = open_ & (max_alpha > limits.max_alpha)
        code = jnp.where(exceeded, SampleStatus.excessive_alpha, code)
    if limits.max_qbar_alpha is not None:
        exceeded = open_ & (code != SampleStatus.excessive_alpha) & (max_qa > limits.max_qbar_alpha)
        code = jnp.where(exceeded, SampleStatus.excessive_qbar_alpha, code)
    return code


# --- the runner ---------------------------------------------------------------------------


def _same_structure(a, b) -> bool:
    """Whether two models differ only in array values (so one compiled program runs both)."""
    dyn_a, static_a = eqx.partition(a, eqx.is_array)
    dyn_b, static_b = eqx.partition(b, eqx.is_array)
    shapes = [(jnp.shape(x), jnp.result_type(x)) for x in jax.tree.leaves(dyn_a)]
    return (
        jax.tree.structure(dyn_a) == jax.tree.structure(dyn_b)
        and shapes == [(jnp.shape(x), jnp.result_type(x)) for x in jax.tree.leaves(dyn_b)]
        and eqx.tree_equal(static_a, static_b) is True
    )


def _nan_in(tree) -> jax.Array:
    leaves = [x for x in jax.tree.leaves(eqx.filter(tree, eqx.is_inexact_array))]
    if not leaves:
        return jnp.asarray(False)
    return jnp.any(jnp.stack([jnp.any(jnp.isnan(x)) for x in leaves]))


BATCHING = ("map", "vmap")
"""How a chunk's samples are flown in its compiled program (`MonteCarlo`'s `batching`)."""


class MonteCarlo:
    """A Monte Carlo campaign: a nominal model, dispersions, and how each flight is flown.

    Args:
        model: the nominal `FlightModel`.
        dispersions: the `DispersionSet` (checked against the model here).
        t1: final time [s]; ts: output grid [s] for peaks and histories.
        seed: master seed (sample i uses fold_in(PRNGKey(seed), i)).
        solver, tolerance, step_control, max_steps: as in `simulate` (under
            ``batching="vmap"`` keep max_steps tight: a chunk runs until its slowest sample
            ends).
        limits: flight checks that mark a sample failed.
        history_channels: `Trajectory.channels` names kept on the output grid.
        history_samples: histories are kept for the samples with index < this.
        config: JSON-ready description of where the campaign came from (for the manifest).
        batching: how a chunk's samples share its one compiled program (`BATCHING`):
            ``"map"`` (default) flies them one after another inside it (`jax.lax.map`), each
            with its own steps, events and branches; ``"vmap"`` flies them in lockstep as
            one vectorised flight (`jax.vmap`): every sample then takes as many steps as the
            slowest, and both sides of every branch are computed. Measured on the 2-core
            machine of `benchmarks/results` (chunks of 64 and 256, 2026-12-14): the Falcon 9
            campaign 268 against 138 flights/s, NESC 06 10018 against 7584 flights/s. Results
            agree to round-off.
    """

    def __init__(
        self,
        model: FlightModel,
        dispersions: DispersionSet,
        *,
        t1: float,
        ts: Sequence[float],
        seed: int = 0,
        solver: str = "tsit5",
        tolerance: Tolerance = Tolerance(),
        step_control: str = "integral",
        max_steps: int = 4096,
        limits: Limits = Limits(),
        history_channels: Sequence[str] = (),
        history_samples: int = 0,
        config: dict | None = None,
        batching: str = "map",
    ):
        check_option("batching", batching, BATCHING)
        check_option("step_control", step_control, set(STEP_CONTROLS))
        if not isinstance(seed, int | np.integer) or not 0 <= int(seed) < 2**32:
            raise ValueError(f"seed must be an integer in [0, 2**32), got {seed!r}")
        if not isinstance(history_samples, int | np.integer) or history_samples < 0:
            raise ValueError(f"history_samples must be an integer >= 0, got {history_samples!r}")
        self.model = model
        self.dispersions = dispersions.check(model)
        unread = model.unread_paths()
        for k, d in enumerate(self.dispersions.dispersions):
            for path in d.paths:
                instead = unread.get(path.replace(" ", ""))
                if instead is not None:
                    raise DispersionError(
                        f"dispersions[{k}] {d.name!r}: path {path!r} is not read by the flight "
                        f"(it starts from its initial state): disperse {instead}"
                    )
        self.t1, self.ts = float(t1), np.asarray(ts, dtype=float)
        self.seed, self.solver, self.tolerance = int(seed), solver, tolerance
        self.step_control = step_control
        self.max_steps, self.limits = int(max_steps), limits
        self.history_channels = tuple(history_channels)
        self.history_samples = int(history_samples)
        self.config = dict(config or {})
        self.batching = batching
        self._compiled: dict[int, object] = {}
        self.compile_seconds: dict[int, float] = {}
        known = set(self._channel_names())
        unknown = [c for c in self.history_channels if c not in known]
        if unknown:
            raise ValueError(
                f"history_channels {unknown} are not channels; known: {', '.join(sorted(known))}"
            )

    def replace(self, **changes) -> MonteCarlo:
        """The same campaign with some constructor arguments changed (model, dispersions, t1,
        ts, seed, solver, tolerance, step_control, max_steps, limits, history_channels,
        history_samples, config, batching); a new object, so nothing compiled is shared with
        this one."""
        kwargs = dict(
            model=self.model,
            dispersions=self.dispersions,
            t1=self.t1,
            ts=self.ts,
            seed=self.seed,
            solver=self.solver,
            tolerance=self.tolerance,
            step_control=self.step_control,
            max_steps=self.max_steps,
            limits=self.limits,
            history_channels=self.history_channels,
            history_samples=self.history_samples,
            config=self.config,
            batching=self.batching,
        )
        unknown = sorted(set(changes) - set(kwargs))
        if unknown:
            raise TypeError(
                f"MonteCarlo.replace: unknown arguments {unknown}; known: {list(kwargs)}"
            )
        kwargs.update(changes)
        return MonteCarlo(kwargs.pop("model"), kwargs.pop("dispersions"), **kwargs)

    @classmethod
    def from_scenario(cls, scenario, dispersions: DispersionSet, *, output_step=1.0, **kw):
        """A campaign over a `Scenario` (its t1, solver, tolerance, step control; output grid
        `output_step`)."""
        if not output_step > 0:
            raise ValueError(f"output_step must be > 0, got {output_step}")
        ts = output_grid(scenario.t0, scenario.t1, output_step, where="output_step")
        kw.setdefault("solver", scenario.solver)
        kw.setdefault("tolerance", scenario.tolerance)
        kw.setdefault("step_control", scenario.step_control)
        return cls(FlightModel.from_scenario(scenario), dispersions, t1=scenario.t1, ts=ts, **kw)

    # -- one sample, traceable --

    def _channel_names(self):
        vehicle, env, y0, _ = self.model.build()

        def names():
            ys = jax.tree.map(lambda a: jnp.stack([a, a]), y0)
            ts = jnp.zeros(2)
            return channels(ts, ys, diagnostics(ts, ys, vehicle, env, jnp.zeros(2, int)), env)

        return jax.eval_shape(names).keys()

    def sample(self, model: FlightModel, index):
        """(summary dict, draws dict, histories dict) of sample `index` (traceable)."""
        dispersed, draws = self.dispersions.sample(model, self.seed, index)
        summary, hist = self.fly(dispersed)
        return summary, draws, hist

    def fly(self, dispersed: FlightModel, adjoint=None):
        """(summary dict, histories dict) of one (already dispersed) model (traceable).

        `adjoint`: diffrax adjoint for derivatives through the flight (default the
        checkpointed reverse mode; `diffrax.ForwardMode()` for jvp/jacfwd).
        """
        vehicle, env, y0, events = dispersed.build()
        if self.limits.max_alpha is not None and self.limits.stop_on_alpha:
            limit = IncidenceLimit(
                self.limits.max_alpha, self.limits.alpha_qbar_floor, _powered_phases(vehicle)
            )
            events = events + (limit,)
        # A dispersed number that is NaN makes the start state NaN: `simulate` then flags the
        # flight `nonfinite` without integrating it. So does a start mass that is not
        # positive (a mass dispersion wide enough to draw one), flagged `invalid_start`: it
        # flew, with its accelerations reversed, and came out `ok`.
        massless = y0.m <= 0
        bad = _nan_in((vehicle, env, events)) | massless
        y0 = jax.tree.map(lambda a: jnp.where(bad, jnp.nan, a), y0)
        kwargs = {} if adjoint is None else {"adjoint": adjoint}
        traj = simulate(
            vehicle,
            env,
            y0,
            t0=dispersed.t0,
            t1=self.t1,
            ts=self.ts,
            events=events,
            solver=self.solver,
            tolerance=self.tolerance,
            step_control=self.step_control,
            max_steps=self.max_steps,
            **kwargs,
        )
        ch, ch_cutoff, ch_end = summary_channels(traj, dispersed)
        summary = flight_summary(traj, dispersed, self.limits, ch, ch_cutoff, ch_end)
        invalid = float(SampleStatus.invalid_start)
        summary["status"] = jnp.where(massless, invalid, summary["status"])
        hist = {c: jnp.where(traj.valid, ch[c], jnp.nan) for c in self.history_channels}
        return summary, hist

    def over_samples(self, fn, indices):
        """`fn` of each of `indices` (traceable), stacked: one after another (`jax.lax.map`) or
        in lockstep (`jax.vmap`), as the campaign's `batching` says."""
        if self.batching == "vmap":
            return jax.vmap(fn)(indices)
        return jax.lax.map(fn, indices)

    def compiled(self, chunk: int):
        """The program for chunks of `chunk` samples, compiled once (and timed).

        While the compilation cache is on (`launchjax.enable_compilation_cache`, as the
        `launchjax` command and each `run` worker have it), its lowered program and executable
        are kept in the cache's program store (`launchjax.programs`), named by everything it
        depends on: the nominal model's structure, the campaign's settings and dispersions
        (`_digest`) and launchjax's source and versions. A later process (another run, each
        worker of a run) then loads the executable instead of tracing, lowering and
        compiling: the falcon9_ft chunk of 64 on the 2-core VM in 2.3-3.0 s, against 5.6 s
        from JAX's cache alone (tracing and lowering 3.3 s, then 2.3 s for the executable).
        """
        if chunk not in self._compiled:

            def batched(model, indices):
                return self.over_samples(lambda i: self.sample(model, i), indices)

            args = (self.model, jnp.zeros(chunk, dtype=jnp.uint32))
            start = time.perf_counter()
            salt = self._digest()
            program = None if salt is None else programs.prepared("chunk", batched, args, salt)
            if program is None:
                program = eqx.filter_jit(batched).lower(*args).compile()
            self._compiled[chunk] = program
            self.compile_seconds[chunk] = time.perf_counter() - start
        return self._compiled[chunk]

    def _digest(self) -> str | None:
        """SHA-256 of everything a chunk's program closes over: the campaign as it pickles
        for the workers (nominal model, dispersions, grid, solver, limits, ...), which is
        exact. None when it does not pickle, or holds an object of a class from outside
        launchjax and its versioned dependencies (`programs.known_module`): such a class's
        code could change without the pickle seeing it, so that program is not stored."""
        import io
        import pickle

        modules = set()

        class Recording(pickle.Pickler):
            def reducer_override(self, obj):
                modules.add(type(obj).__module__)
                if isinstance(obj, type):
                    modules.add(obj.__module__)
                return NotImplemented

        buffer = io.BytesIO()
        try:
            Recording(buffer, protocol=pickle.HIGHEST_PROTOCOL).dump(self.__getstate__())
        except Exception:  # noqa: BLE001 - a model or dispersion that does not pickle
            return None
        if not all(programs.known_module(m) for m in modules):
            return None
        return hashlib.sha256(buffer.getvalue()).hexdigest()

    def run_indices(self, indices, chunk: int | None = None, model=None) -> dict[str, np.ndarray]:
        """Columns (index, status, summaries, disp.*) for the given global sample indices,
        computed in fixed-shape chunks (the last one padded), plus ``hist.<channel>``.

        `model`: another nominal `FlightModel` of the same structure (e.g. with tuned gains,
        `tuning.apply_parameters`) dispersed the same way; it reuses the compiled program.
        """
        model = self.model if model is None else model
        if not _same_structure(model, self.model):
            raise ValueError(
                "model must have the structure of the campaign's model (only array values "
                "may differ); build a new MonteCarlo for another structure"
            )
        indices = np.asarray(indices, dtype=np.int64)
        if indices.ndim != 1 or indices.size == 0 or indices.min() < 0 or indices.max() >= 2**32:
            raise ValueError("indices must be a non-empty 1-D array of integers in [0, 2**32)")
        chunk = int(chunk or indices.size)
        parts = []
        for start in range(0, indices.size, chunk):
            part = indices[start : start + chunk]
            padded = np.concatenate([part, np.full(chunk - part.size, part[0])])
            summary, draws, hist = self.compiled(chunk)(model, jnp.asarray(padded, jnp.uint32))
            cols = {"index": part}
            cols.update({k: np.asarray(v)[: part.size] for k, v in summary.items()})
            cols["status"] = cols["status"].astype(np.int8)
            for name, v in draws.items():
                v = np.asarray(v)[: part.size]
                if v.ndim == 1:
                    cols[f"disp.{name}"] = v
                else:
                    flat = v.reshape(v.shape[0], -1)
                    for j in range(flat.shape[1]):
                        cols[f"disp.{name}[{j}]"] = flat[:, j]
            for c, v in hist.items():
                cols[f"hist.{c}"] = np.asarray(v)[: part.size]
            parts.append(cols)
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    # -- a campaign --

    def describe(self) -> dict:
        """The configuration as JSON (hashed into the manifest: resume needs it unchanged)."""
        return {
            "config": self.config,
            # The nominal model itself, so that a resume from Python (no file in `config`)
            # refuses a changed vehicle, environment or start as the CLI's file text does.
            "model": programs.tree_digest(self.model),
            "seed": self.seed,
            "t1": self.t1,
            "ts": self.ts.tolist(),
            "solver": self.solver,
            "tolerance": dataclasses_asdict(self.tolerance),
            "step_control": self.step_control,
            "max_steps": self.max_steps,
            "limits": dataclasses.asdict(self.limits),
            "dispersions": self.dispersions.describe(),
            "history_channels": list(self.history_channels),
            "history_samples": self.history_samples,
            "batching": self.batching,
        }

    def run(
        self,
        n: int,
        out=None,
        *,
        chunk: int = 256,
        resume: bool = False,
        progress: bool = True,
        workers: int = 1,
    ) -> MonteCarloResult:
        """Fly samples 0..n-1 in chunks; with `out`, write them there (resumable).

        Args:
            n: number of samples.
            out: output directory (None: keep the results in memory).
            chunk: samples per compiled call (memory and throughput; not the results).
            resume: continue the run in `out` (same configuration, seed and chunk; n may
                grow): completed chunks are kept, the rest computed.
            progress: show a progress bar (samples/s, ETA) on stderr.
            workers: processes that fly the chunks (1: this one). Each of more is a fresh
                Python process that compiles the campaign's program itself (or loads it from
                the persistent cache) and, with its one XLA thread (`launchjax.threads`),
                keeps one core busy: use as many as there are cores. The results do not
                depend on it (sample i is keyed by i). The campaign must pickle, and a script
                that calls this must do so under ``if __name__ == "__main__":`` (the workers
                are spawned, and import the script's main module again). Measured on this
                project's 2-vCPU VM (2026-12-24, the built-in falcon9_ft campaign, chunks of
                256): one process flies 340-370 flights/s; 2 workers 590-700 flights/s once
                they fly, each nearly as fast as one process alone, after a start of ~25 s (spawn,
                import, and both compiling at once; a few seconds when the persistent
                compilation cache holds the program). Short runs see less: 2048 samples took
                29 s end to end. The workers use this process's compilation cache
                (`_cache_settings`), and the chunk's program stored there (`compiled`): a
                second `launchjax montecarlo falcon9_ft -n 2048 --workers 2` ran in 15.4 s
                (2026-12-25).
        """
        if not isinstance(n, int | np.integer) or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}")
        if not isinstance(chunk, int | np.integer) or chunk < 1:
            raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
        if not isinstance(workers, int | np.integer) or isinstance(workers, bool) or workers < 1:
            raise ValueError(f"workers must be a positive integer, got {workers!r}")
        n, chunk, workers = int(n), int(chunk), int(workers)
        plan = [(k, s, min(s + chunk, n)) for k, s in enumerate(range(0, n, chunk))]
        store = None if out is None else _Store(pathlib.Path(out), self, n, chunk, resume)
        pending = [p for p in plan if store is None or not store.done(*p)]
        bar = _progress(n, n - sum(p[2] - p[1] for p in pending), progress)
        columns = {}
        try:
            for k, start, stop, cols, seconds in self._fly_chunks(pending, chunk, workers):
                if store is None:
                    columns[k] = cols
                else:
                    store.write(k, start, stop, cols, seconds)
                bar.update(stop - start)
        finally:
            bar.close()
        if store is not None:
            return MonteCarloResult(pathlib.Path(out))
        parts = [columns[k] for k in sorted(columns)]
        merged = {key: np.concatenate([c[key] for c in parts]) for key in parts[0]}
        return MonteCarloResult.from_columns(merged, self.ts, self.history_samples)

    def _fly_chunks(self, pending, chunk: int, workers: int):
        """(k, start, stop, columns, seconds) of each pending chunk, as they are done: here,
        or in `workers` processes (a chunk each at a time, in order of submission)."""
        if workers == 1 or len(pending) <= 1:
            for k, start, stop in pending:
                t = time.perf_counter()
                cols = self.run_indices(np.arange(start, stop), chunk)
                yield k, start, stop, cols, time.perf_counter() - t
            return
        import concurrent.futures
        import multiprocessing
        import pickle

        # "spawn": a fresh interpreter, so that importing launchjax there makes its own JAX
        # client (a forked one would share this process's threads' state).
        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=min(workers, len(pending)),
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_worker_start,
            initargs=(pickle.dumps(self), _cache_settings()),
        )
        with pool:
            futures = {
                pool.submit(_worker_chunk, start, stop, chunk): (k, start, stop)
                for k, start, stop in pending
            }
            for future in concurrent.futures.as_completed(futures):
                k, start, stop = futures[future]
                cols, seconds, compile_seconds = future.result()
                if compile_seconds is not None:  # a worker's first chunk: its compilation
                    self.compile_seconds.setdefault(chunk, compile_seconds)
                yield k, start, stop, cols, seconds

    def __getstate__(self):
        state = self.__dict__.copy()  # compiled programs do not pickle: made again on use
        state["_compiled"], state["compile_seconds"] = {}, {}
        return state


_WORKER_CAMPAIGN: MonteCarlo | None = None
"""The campaign of a `MonteCarlo.run` worker process (set by `_worker_start`)."""


def _cache_settings() -> dict:
    """This process's persistent-compilation-cache settings, for its workers: a spawned
    worker starts with JAX's defaults and sees only the environment, so a cache switched on
    in code (`launchjax.enable_compilation_cache`, as the `launchjax` command does) would be
    off there and every worker would compile the campaign's program afresh (measured,
    falcon9_ft, 512 samples in 2 workers: 75 s for a second run as for the first)."""
    names = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")
    return {name: getattr(jax.config, name) for name in names}


def _worker_start(payload: bytes, cache: dict | None = None) -> None:
    import pickle

    global _WORKER_CAMPAIGN
    for name, value in (cache or {}).items():
        if value is not None:
            jax.config.update(name, value)
    _WORKER_CAMPAIGN = pickle.loads(payload)


def _worker_chunk(start: int, stop: int, chunk: int):
    """(columns, seconds, compile seconds or None) of one chunk, in a worker process."""
    mc = _WORKER_CAMPAIGN
    first = chunk not in mc.compile_seconds
    t = time.perf_counter()
    cols = mc.run_indices(np.arange(start, stop), chunk)
    return cols, time.perf_counter() - t, mc.compile_seconds[chunk] if first else None


def dataclasses_asdict(module) -> dict:
    return {f.name: float(getattr(module, f.name)) for f in dataclasses.fields(module)}


def _progress(total, initial, enabled):
    from tqdm import tqdm  # plain text: also in notebooks, without ipywidgets

    return tqdm(
        total=total,
        initial=initial,
        unit="flight",
        unit_scale=True,
        disable=not enabled,
        file=sys.stderr,
        desc="montecarlo",
        smoothing=0.1,
    )


def versions() -> dict:
    """Versions and machine, for manifests and benchmarks."""
    import diffrax
    import jaxlib

    from launchjax import __version__

    return {
        "launchjax": __version__,
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "diffrax": diffrax.__version__,
        "equinox": eqx.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "device": str(jax.devices()[0]),
        "system": platform.platform(),
    }


# --- storage --------------------------------------------------------------------------


def _atomic_write(path: pathlib.Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


class _Store:
    """The output directory of a campaign: chunk files and the manifest."""

    def __init__(self, root: pathlib.Path, mc: MonteCarlo, n: int, chunk: int, resume: bool):
        self.root, self.mc = root, mc
        config = mc.describe()
        digest = hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()
        path = root / "manifest.json"
        if path.exists():
            manifest = json.loads(path.read_text())
            if not resume:
                raise FileExistsError(
                    f"{root} already holds a Monte Carlo run; use resume=True (--resume) to "
                    "continue it, or another directory"
                )
            if manifest.get("config_hash") != digest:
                raise ValueError(
                    f"{root}: the configuration differs from the run there (seed, scenario, "
                    "dispersions or options changed): cannot resume"
                )
            if manifest["chunk"] != chunk:
                raise ValueError(
                    f"{root}: the run there used chunk={manifest['chunk']}; resume with the same"
                )
            if n < manifest["n"]:
                raise ValueError(f"{root}: the run there has n={manifest['n']}; n cannot shrink")
        else:
            manifest = {
                "format": FORMAT,
                "config": config,
                "config_hash": digest,
                "chunk": chunk,
                "chunks": {},
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            }
        manifest.update(n=n, seed=mc.seed, versions=versions())
        self.manifest = manifest
        (root / "samples").mkdir(parents=True, exist_ok=True)
        if mc.history_channels and mc.history_samples:
            (root / "histories").mkdir(exist_ok=True)
        self._save()

    def done(self, k, start, stop) -> bool:
        rec = self.manifest["chunks"].get(str(k))
        return rec is not None and rec["start"] == start and rec["stop"] == stop

    def write(self, k, start, stop, cols, seconds) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = {key: v for key, v in cols.items() if not key.startswith("hist.")}
        name = f"chunk-{k:06d}"
        _atomic_write(
            self.root / "samples" / f"{name}.parquet",
            lambda p: pq.write_table(pa.table(table), p, compression="zstd"),
        )
        rec = {"start": start, "stop": stop, "seconds": round(seconds, 3)}
        keep = cols["index"] < self.mc.history_samples
        if self.mc.history_channels and np.any(keep):
            hist = {key[5:]: v[keep] for key, v in cols.items() if key.startswith("hist.")}
            _atomic_write(
                self.root / "histories" / f"{name}.nc",
                lambda p: _write_histories(p, cols["index"][keep], self.mc.ts, hist),
            )
            rec["histories"] = f"histories/{name}.nc"
        self.manifest["chunks"][str(k)] = rec
        self._save()

    def _save(self) -> None:
        self.manifest["updated"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        text = json.dumps(self.manifest, indent=1, sort_keys=True)
        _atomic_write(self.root / "manifest.json", lambda p: p.write_text(text))


def _write_histories(path, index, ts, hist) -> None:
    from scipy.io import netcdf_file

    with netcdf_file(path, "w") as f:
        f.createDimension("sample", len(index))
        f.createDimension("time", len(ts))
        f.createVariable("index", "i", ("sample",))[:] = index.astype(np.int32)
        f.createVariable("time_s", "d", ("time",))[:] = ts
        for c, v in hist.items():
            f.createVariable(c, "d", ("sample", "time"))[:] = v


# --- results --------------------------------------------------------------------------


class MonteCarloResult:
    """The samples of a campaign (from a directory, or in memory) and their statistics."""

    def __init__(self, root: pathlib.Path | None = None):
        self.root = None if root is None else pathlib.Path(root)
        self._table = None
        self._hist = None
        self.ts = None
        if self.root is not None:
            self.manifest = json.loads((self.root / "manifest.json").read_text())
            self.ts = np.asarray(self.manifest["config"]["ts"])
        else:
            self.manifest = None

    @classmethod
    def load(cls, root) -> MonteCarloResult:
        """A result from a run's output directory."""
        return cls(pathlib.Path(root))

    @classmethod
    def from_columns(cls, cols: dict, ts, history_samples: int) -> MonteCarloResult:
        import pandas as pd

        res = cls()
        res.ts = np.asarray(ts)
        res._table = pd.DataFrame({k: v for k, v in cols.items() if not k.startswith("hist.")})
        keep = cols["index"] < history_samples
        res._hist = {
            "index": cols["index"][keep],
            **{k[5:]: v[keep] for k, v in cols.items() if k.startswith("hist.")},
        }
        return res

    @property
    def table(self):
        """pandas DataFrame, one row per sample (sorted by index)."""
        if self._table is None:
            import pandas as pd

            files = sorted((self.root / "samples").glob("chunk-*.parquet"))
            done = {f"chunk-{int(k):06d}.parquet" for k in self.manifest["chunks"]}
            frames = [pd.read_parquet(f) for f in files if f.name in done]
            self._table = pd.concat(frames, ignore_index=True).sort_values("index")
            self._table = self._table.reset_index(drop=True)
        return self._table

    @property
    def histories(self) -> dict:
        """{"index": (k,), channel: (k, n_times)} for the samples that kept histories."""
        if self._hist is None:
            from scipy.io import netcdf_file

            parts = []
            for rec in sorted(self.manifest["chunks"].values(), key=lambda r: r["start"]):
                if "histories" in rec:
                    with netcdf_file(self.root / rec["histories"], "r", mmap=False) as f:
                        parts.append({k: np.array(v[:]) for k, v in f.variables.items()})
            if parts:
                self._hist = {
                    k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k != "time_s"
                }
            else:
                self._hist = {"index": np.zeros(0, int)}
        return self._hist

    @property
    def ok(self) -> np.ndarray:
        """True for the samples that enter the statistics."""
        return self.table["status"].to_numpy() == SampleStatus.ok

    def status_counts(self) -> dict[str, int]:
        counts = self.table["status"].value_counts()
        return {SampleStatus(int(k)).name: int(v) for k, v in sorted(counts.items())}

    def _mask(self, column):
        return self.ok & np.isfinite(self.table[column].to_numpy())

    def statistics(self, columns: Sequence[str] | None = None) -> dict[str, dict]:
        """describe() of each summary column over the ok samples where it applies."""
        from launchjax import stats

        skip = {"index", "status"}
        names = columns or [c for c in self.table.columns if c not in skip]
        out = {}
        for c in names:
            mask = self._mask(c)
            if mask.any():
                out[c] = stats.describe(self.table[c].to_numpy(), mask=mask)
        return out

    def ellipse(self, x: str, y: str, n_sigma: float | None = None, probability=None):
        """Dispersion ellipse of two columns over the ok samples (default 3 sigma)."""
        from launchjax import stats

        mask = self._mask(x) & self._mask(y)
        return stats.dispersion_ellipse(
            self.table[x].to_numpy(),
            self.table[y].to_numpy(),
            mask=mask,
            n_sigma=n_sigma,
            probability=probability,
        )

    def requirement(self, column, limit, side="upper", probability=0.99865, confidence=0.9):
        """Order-statistics check that `column` <= (or >=) `limit` (Hanson & Beard).

        Failed samples count as violations, and so do ok samples where the column does not
        apply (NaN, e.g. an impact point of a flight that reached orbit): conservative. An
        infinite value (an unbound orbit's apogee) is compared with the limit like any other.
        """
        from launchjax import stats

        values = self.table[column].to_numpy()
        mask = self.ok & ~np.isnan(values)
        return stats.requirement_check(
            values,
            limit,
            side=side,
            probability=probability,
            confidence=confidence,
            mask=mask,
            extra_failures=int((~mask).sum()),
        )

    def failure_rate(self) -> dict:
        from launchjax import stats

        return stats.failure_rate(self.ok)
