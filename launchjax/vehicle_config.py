"""Launch-vehicle data files: the [vehicle] (type = "launch_vehicle") and [launch_site] tables.

[vehicle]
type = "launch_vehicle"
payload_mass_kg = 20000.0
[[vehicle.stages]]
dry_mass_kg, propellant_mass_kg, n_engines, gimbal_point_m = [x, y, z],
coast_time_s = 0, engine_out_time_s (absent: none), misalignment_deg = [pitch, yaw]
(each within [-45, 45], as delta_max_deg)
[vehicle.stages.engine]       any two of thrust (thrust_sl_n | thrust_vac_n), mass_flow_kg_s
                              and Isp (isp_sl_s | isp_vac_s); exit_area_m2
[vehicle.stages.mass]         cg_full_m, cg_empty_m, inertia_full_kg_m2, inertia_empty_kg_m2
                              (of the stack while this stage burns; linear in between)
[vehicle.stages.aero]         an aero table of `scenario` (type = "axisymmetric", ...)
[vehicle.stages.actuator]     delta_max_deg, time_constant_s, rate_max_deg_s
[vehicle.stages.throttle]     times_s, values
[vehicle.gimbal_command]      type = "zero" | "constant" (delta_deg, kappa_deg,
                              roll_moment_n_m) | "schedule" (times_s, pitch_deg, yaw_deg)

[launch_site]  latitude_deg, longitude_deg, altitude_m, azimuth_deg, tower_height_m
"""

from __future__ import annotations

import numpy as np

from launchjax._toml import ScenarioError, Table
from launchjax.constants import DEG
from launchjax.control import AttitudeController, Schedule
from launchjax.guidance import (
    AbstractGuidance,
    GravityTurn,
    LinearTangent,
    PitchProgram,
    SequencedGuidance,
)
from launchjax.launch_site import LaunchSite
from launchjax.launch_vehicle import LaunchVehicle, Stage
from launchjax.massprops import LinearMassProperties, TabulatedMassProperties
from launchjax.propulsion import Engine, ThrottleSchedule
from launchjax.tvc import ConstantGimbal, GimbalActuator, GimbalSchedule, ZeroGimbal

__all__ = ["parse_launch_vehicle", "parse_launch_site"]


def _engine(t: Table) -> Engine:
    keys = {
        "thrust_sl_n": "thrust_sl",
        "thrust_vac_n": "thrust_vac",
        "mass_flow_kg_s": "mass_flow",
        "isp_sl_s": "isp_sl",
        "isp_vac_s": "isp_vac",
    }
    given = {arg: t.get(key, lo=0, strict_lo=True) for key, arg in keys.items() if key in t.data}
    area = t.get("exit_area_m2", 0.0, lo=0)
    t.done()
    with t.naming():
        return Engine.from_performance(exit_area=area, **given)


def _inertia(t: Table, key: str):
    try:
        ndim = np.ndim(np.asarray(t.data.get(key, []), dtype=float))
    except (TypeError, ValueError):
        ndim = 1  # not numbers: t.vector names the key and the value
    return t.vector(key, (3, 3) if ndim == 2 else (3,))


def _mass(t: Table, m_empty: float, m_full: float):
    if "masses_kg" in t.data:  # tabulated against mass
        masses = t.vector("masses_kg", (None,))
        n = len(masses)
        try:
            ndim = np.ndim(np.asarray(t.data.get("inertia_kg_m2", []), dtype=float))
        except (TypeError, ValueError):
            ndim = 2  # not numbers: t.vector names the key and the value
        inertia = t.vector("inertia_kg_m2", (n, 3, 3) if ndim == 3 else (n, 3))
        cg = t.vector("cg_m", (n, 3))
        t.done()
        if masses[0] > m_empty or masses[-1] < m_full:
            raise ScenarioError(
                f"{t.path}.masses_kg must cover the stage's burn, [{m_empty}, {m_full}] kg, got "
                f"[{masses[0]}, {masses[-1]}]"
            )
        with t.naming():
            return TabulatedMassProperties(masses, cg, inertia)
    cg_empty, cg_full = t.vector("cg_empty_m", (3,)), t.vector("cg_full_m", (3,))
    j_empty, j_full = _inertia(t, "inertia_empty_kg_m2"), _inertia(t, "inertia_full_kg_m2")
    with t.naming():  # e.g. a principal moment <= 0
        props = LinearMassProperties(m_empty, m_full, cg_empty, cg_full, j_empty, j_full)
    t.done()
    return props


def _actuator(t: Table) -> GimbalActuator:
    out = GimbalActuator(
        delta_max=t.get("delta_max_deg", 5.0, lo=0, hi=45, strict_lo=True) * DEG,
        time_constant=t.get("time_constant_s", 0.05, lo=0, strict_lo=True),
        rate_max=t.get("rate_max_deg_s", 20.0, lo=0, strict_lo=True) * DEG,
    )
    t.done()
    return out


def _throttle(t: Table) -> ThrottleSchedule:
    if not t.data:
        return ThrottleSchedule()
    times = t.vector("times_s", (None,))
    values = t.vector("values", (len(times),))
    t.done()
    with t.naming():
        return ThrottleSchedule(times, values)


def _command(t: Table):
    kind = t.choice("type", {"zero", "constant", "schedule"}, "zero")
    if kind == "zero":
        out = ZeroGimbal()
    elif kind == "constant":
        out = ConstantGimbal(
            delta=t.get("delta_deg", 0.0, lo=0, hi=45) * DEG,
            kappa=t.get("kappa_deg", 0.0) * DEG,
            roll_moment=t.get("roll_moment_n_m", 0.0),
        )
    else:
        times = t.vector("times_s", (None,))
        pitch = t.vector("pitch_deg", (len(times),)) * DEG
        yaw = t.vector("yaw_deg", (len(times),)) * DEG
        with t.naming():  # e.g. times not increasing
            out = GimbalSchedule(times, pitch, yaw)
    t.done()
    return out


def _schedule(t: Table, key: str, default: float, unit_scale: float = 1.0) -> Schedule:
    """A gain given as a number, or as a table {knots = [...], values = [...], variable}."""
    t.used.add(key)
    raw = t.data.get(key, default)
    if isinstance(raw, int | float) and not isinstance(raw, bool):
        value = t.get(key, default, lo=0, strict_lo=True)
        return Schedule.constant(value * unit_scale)
    sub = t.table(key)
    variable = sub.choice("variable", {"time", "qbar"}, "time")
    knots = sub.vector("knots", (None,))
    values = sub.vector("values", (len(knots),)) * unit_scale
    sub.done()
    with sub.naming():
        return Schedule(knots, values, variable)


def _guidance(t: Table, plane_normal_i) -> AbstractGuidance:
    kind = t.choice("type", {"gravity_turn", "pitch_program", "linear_tangent"}, "gravity_turn")
    if kind == "gravity_turn":
        out = GravityTurn(
            plane_normal_i,
            kick_time=t.get("kick_time_s", 10.0, lo=0),
            kick_angle=t.get("kick_angle_deg", 3.0, lo=-45, hi=45) * DEG,
            kick_duration=t.get("kick_duration_s", 10.0, lo=0, strict_lo=True),
            blend_duration=t.get("blend_duration_s", 10.0, lo=0, strict_lo=True),
            reference=t.choice("reference", {"earth", "air"}, "earth"),
            in_plane=t.choice("in_plane", {True, False}, True),
        )
    elif kind == "pitch_program":
        times = t.vector("times_s", (None,))
        elevation = t.vector("elevation_deg", (len(times),), lo=-90, hi=90)  # above horizontal
        with t.naming():
            out = PitchProgram(plane_normal_i, times, elevation * DEG)
    else:
        out = LinearTangent(
            plane_normal_i,
            t0=t.get("t0_s", 0.0),
            tan_theta0=t.get("tan_theta0"),
            rate=t.get("rate_per_s"),
        )
    t.done()
    return out


def _control(t: Table, plane_normal_i, omega_e: float):
    """The gimbal command: open loop ([vehicle.gimbal_command]) or attitude control."""
    kind = t.choice("type", {"attitude_pd"}, "attitude_pd")
    guidance = _guidance(t.table("guidance"), plane_normal_i)
    if "upper_stage_guidance" in t.data:
        guidance = SequencedGuidance(
            guidance,
            _guidance(t.table("upper_stage_guidance"), plane_normal_i),
            switch_time=t.get("switch_time_s", lo=0),
            blend_duration=t.get("switch_blend_s", 5.0, lo=0, strict_lo=True),
        )
    out = AttitudeController(
        guidance,
        omega_n=_schedule(t, "omega_n_rad_s", 2.0),
        zeta=_schedule(t, "zeta", 0.7),
        omega_n_roll=_schedule(t, "omega_n_roll_rad_s", 1.0),
        zeta_roll=_schedule(t, "zeta_roll", 0.7),
        omega_e=omega_e,
    )
    del kind
    t.done()
    return out


def parse_launch_vehicle(t: Table, parse_aero, plane_normal_i=None, omega_e=0.0) -> LaunchVehicle:
    """A `LaunchVehicle` from its [vehicle] table; `parse_aero(table)` reads an aero table.

    `plane_normal_i` (the launch plane, from the launch site) and `omega_e` (the Earth rate)
    are needed by a [vehicle.control] table.
    """
    t.choice("type", {"launch_vehicle"})
    payload = t.get("payload_mass_kg", lo=0)
    stage_tables = t.tables("stages")
    if not stage_tables:
        raise ScenarioError(
            "vehicle.stages: a launch vehicle needs at least one [[vehicle.stages]]"
        )
    masses = [
        (
            s.get("dry_mass_kg", lo=0, strict_lo=True),
            s.get("propellant_mass_kg", lo=0, strict_lo=True),
        )
        for s in stage_tables
    ]
    stages = []
    for k, s in enumerate(stage_tables):
        dry, prop = masses[k]
        m_full = payload + sum(d + p for d, p in masses[k:])
        s.get("n_engines", lo=1)
        n_engines = s.data["n_engines"]
        if not isinstance(n_engines, int):
            raise ScenarioError(f"{s.path}.n_engines must be an integer, got {n_engines!r}")
        stages.append(
            Stage(
                dry_mass=dry,
                propellant_mass=prop,
                engine=_engine(s.table("engine")),
                n_engines=n_engines,
                massprops=_mass(s.table("mass"), m_full - prop, m_full),
                aero=parse_aero(s.table("aero")),
                gimbal_point=s.vector("gimbal_point_m", (3,), (0.0, 0.0, 0.0)),
                actuator=_actuator(s.table("actuator")),
                throttle=_throttle(s.table("throttle")),
                engine_out_time=s.get("engine_out_time_s", np.inf, lo=0),
                coast_time=s.get("coast_time_s", 0.0, lo=0),
                # Within delta_max_deg's bound: the two together below 90 deg.
                misalignment=s.vector("misalignment_deg", (2,), (0.0, 0.0), lo=-45, hi=45) * DEG,
            )
        )
        s.done()
    if "control" in t.data and "gimbal_command" in t.data:
        raise ScenarioError(
            f"{t.path}: give [vehicle.control] or [vehicle.gimbal_command], not both"
        )
    if "control" in t.data:
        if plane_normal_i is None:
            raise ScenarioError(f"{t.path}.control needs a [launch_site]")
        command = _control(t.table("control"), plane_normal_i, omega_e)
    else:
        command = _command(t.table("gimbal_command"))
    vehicle = LaunchVehicle(stages, payload, command)
    t.done()
    return vehicle


def parse_launch_site(t: Table) -> LaunchSite:
    """A `LaunchSite` from its [launch_site] table."""
    site = LaunchSite(
        latitude=t.get("latitude_deg", 0.0, lo=-90, hi=90) * DEG,
        longitude=t.get("longitude_deg", 0.0, lo=-360, hi=360) * DEG,
        altitude=t.get("altitude_m", 0.0, lo=-500, hi=9000),
        azimuth=t.get("azimuth_deg", 90.0, lo=-360, hi=360) * DEG,
        tower_height=t.get("tower_height_m", 60.0, lo=0, hi=500),
    )
    t.done()
    return site
