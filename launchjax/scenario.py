"""Scenario files: a TOML file that fully describes a flight, validated on load.

Every key carries its unit in its name (`altitude_m`, `latitude_deg`); degrees are accepted at
this edge only and converted once. Unknown keys, wrong types and out-of-range values raise
`ScenarioError` naming the key path, the value and what is allowed, before any integration.

Layout (every table but [vehicle] and [initial] optional)::

    [simulation]  t_final_s, t_start_s = 0, output_step_s = 0.1, solver = "tsit5",
                  tolerance_scale = 1, step_control = "integral" | "pi" (`simulate`),
                  max_steps = 16384, events = ["ground_impact"]
                  (also "apogee", "apogee_terminal": the flight ends there),
                  target_orbit_altitude_m (optional: cut-off at that circular orbit's energy)
    [earth]       shape = "wgs84" | "sphere" | "flat", radius_m, rotation_rate_rad_s
    [gravity]     model = "zonal" | "j2" | "point_mass" | "uniform", mu_m3_s2 (not uniform),
                  radius_m (zonal, j2), j (list, zonal; required with the nesc preset), j2,
                  g_m_s2 (uniform); another model's key is refused
    [atmosphere]  model = "us76" | "exponential" | "vacuum", density_kg_m3, scale_height_m,
                  temperature_k
    [wind]        model = "none" | "constant" | "profile" | "linear_shear" |
                  "directional_profile", velocity_ned_m_s, altitudes_m, shear_ned_per_m (1/s),
                  reference_altitude_m (or velocity_uen_m_s, shear_uen_per_m: the same in
                  Up-East-North components); speed_m_s, direction_from_deg (blowing from,
                  clockwise from north), scale (directional_profile)
    [vehicle]     mass_kg, inertia_kg_m2 ([3] or [3][3]; principal moments J_1 + J_2 >= J_3),
                  cg_m  (type = "launch_vehicle": `vehicle_config`; type = "rocket", with a
                  rail [launch_site]: `rocket_config`)
    [[vehicle.aero]] type = "constant_drag" | "rate_damping" | "axisymmetric" | "wind_axis"
                  and that model's keys (see `_AERO`; knots alpha_total_deg in [0, 180],
                  alpha_deg in [-180, 180], beta_deg in [-90, 90], mach >= 0)
    [initial]     latitude_deg, longitude_deg, altitude_m (with ground_impact: above the
                  ground, or on it climbing), velocity_ned_m_s,
                  euler_ned_deg (yaw, pitch, roll), body_rates_deg_s,
                  rates_relative_to = "inertial" | "earth"

The `NESC` presets (`earth.preset = "nesc"`) set the check cases' WGS-84 Earth, mu, J2 and
rate in one line.
"""

from __future__ import annotations

import dataclasses
import pathlib
import tomllib
from collections.abc import Callable

import numpy as np

from launchjax import aero, atmosphere, frames, gravity, wind
from launchjax._toml import ScenarioError
from launchjax._toml import Table as _Table
from launchjax.constants import DEG, NESC_J2, NESC_MU, NESC_OMEGA, WGS84_A, WGS84_MU, WGS84_OMEGA
from launchjax.dynamics import FlightState
from launchjax.environment import EllipsoidEarth, Environment, FlatEarth
from launchjax.events import Apogee, GroundImpact, OrbitInsertion
from launchjax.initial import initial_state
from launchjax.launch_site import LaunchSite
from launchjax.numerics import check_knots, output_grid
from launchjax.rocket_config import parse_rail_site, parse_rocket
from launchjax.simulate import MAX_STEPS, SOLVERS, STEP_CONTROLS, Tolerance, simulate_stored
from launchjax.trajectory import Trajectory
from launchjax.vehicle import AbstractVehicle, RigidBody
from launchjax.vehicle_config import parse_launch_site, parse_launch_vehicle

__all__ = ["Scenario", "ScenarioError", "load_scenario", "parse_scenario"]


@dataclasses.dataclass(frozen=True)
class Scenario:
    """A flight ready to simulate: models, initial state and simulation options."""

    name: str
    title: str
    vehicle: AbstractVehicle
    env: Environment
    y0: FlightState
    t0: float
    t1: float
    ts: np.ndarray
    solver: str
    tolerance: Tolerance
    max_steps: int
    events: tuple
    site: LaunchSite | None = None
    step_control: str = "integral"

    def options(self) -> dict:
        """The keyword arguments of `launchjax.simulate` this scenario flies with."""
        return dict(
            t0=self.t0,
            t1=self.t1,
            ts=self.ts,
            solver=self.solver,
            tolerance=self.tolerance,
            step_control=self.step_control,
            max_steps=self.max_steps,
            events=self.events,
        )

    def simulate(self, y0: FlightState | None = None, **overrides) -> Trajectory:
        """Run the flight from `y0` (default the scenario's); keyword overrides go to `simulate`.

        Compiled once per scenario structure. While the compilation cache is on, the lowered
        program is also kept on disk, so that another process flying a scenario of the same
        structure skips tracing it (`launchjax.programs`).
        """
        kwargs = self.options() | overrides
        y0 = self.y0 if y0 is None else y0
        return simulate_stored(self.vehicle, self.env, y0, **kwargs)


def _earth(t: _Table):
    preset = t.choice("preset", {"nesc", "wgs84"}, "wgs84")
    shape_name = t.choice("shape", {"wgs84", "sphere", "flat"}, "wgs84")
    if shape_name == "wgs84" and "radius_m" in t.data:
        raise ScenarioError(
            "earth.radius_m is for shape 'sphere' or 'flat' (the WGS 84 ellipsoid has its own axes)"
        )
    radius = t.get("radius_m", WGS84_A, lo=0, strict_lo=True)
    default_rate = NESC_OMEGA if preset == "nesc" else WGS84_OMEGA
    rate = t.get("rotation_rate_rad_s", 0.0 if shape_name == "flat" else default_rate)
    if shape_name == "flat" and rate != 0.0:
        raise ScenarioError(f"earth.rotation_rate_rad_s = {rate} must be 0 for shape 'flat'")
    shape = {
        "wgs84": lambda: EllipsoidEarth(),
        "sphere": lambda: EllipsoidEarth.sphere(radius),
        "flat": lambda: FlatEarth(radius),
    }[shape_name]()
    t.done()
    return preset, shape, rate


def _gravity(t: _Table, preset: str, flat: bool):
    default = "j2" if preset == "nesc" else "zonal"
    model = t.choice("model", {"zonal", "j2", "point_mass", "uniform"}, default)
    if model == "uniform" and not flat:
        # Uniform gravity points along -x: down on the flat Earth only (x is its up).
        raise ScenarioError("gravity.model = 'uniform' needs earth.shape = 'flat'")
    # Each model reads only its own keys: the others are then unknown keys (`done`), not
    # silently unused (a radius given to point-mass gravity, mu to uniform gravity).
    if model != "uniform":
        mu = t.get("mu_m3_s2", NESC_MU if preset == "nesc" else WGS84_MU, lo=0, strict_lo=True)
    if model in ("zonal", "j2"):
        radius = t.get("radius_m", WGS84_A, lo=0, strict_lo=True)
    if model == "zonal":
        if preset == "nesc" and "j" not in t.data:
            # The check cases define mu and J2 only; WGS 84's J2..J4 would mix two models.
            raise ScenarioError(
                "gravity.model = 'zonal' with earth.preset = 'nesc' needs gravity.j "
                "(the NESC preset defines J2 only: its model is 'j2')"
            )
        j = t.vector("j", (None,), gravity.ZonalGravity.wgs84().j)
        out = gravity.ZonalGravity(mu=mu, radius=radius, j=j)
    elif model == "j2":
        j2 = t.get("j2", NESC_J2 if preset == "nesc" else gravity.J2Gravity().j2)
        out = gravity.J2Gravity(mu=mu, radius=radius, j2=j2)
    elif model == "point_mass":
        out = gravity.PointMassGravity(mu=mu)
    else:
        g = t.get("g_m_s2", 9.80665, lo=0, strict_lo=True)
        out = gravity.UniformGravity(g=g, direction=(-1.0, 0.0, 0.0))
    t.done()
    return out


def _atmosphere(t: _Table):
    model = t.choice("model", {"us76", "exponential", "vacuum"}, "us76")
    if model == "us76":
        out = atmosphere.USStandardAtmosphere1976()
    elif model == "vacuum":
        out = atmosphere.Vacuum()
    else:
        out = atmosphere.ExponentialAtmosphere(
            rho0=t.get("density_kg_m3", 1.225, lo=0, strict_lo=True),
            scale_height=t.get("scale_height_m", 8500.0, lo=0, strict_lo=True),
            temperature=t.get("temperature_k", 288.15, lo=0, strict_lo=True),
        )
    t.done()
    return out


def _wind_vector(t: _Table, quantity: str, unit: str, shape) -> np.ndarray:
    """`{quantity}_ned_{unit}` or `{quantity}_uen_{unit}` (exactly one), in NED components."""
    ned, uen = f"{quantity}_ned_{unit}", f"{quantity}_uen_{unit}"
    if ned in t.data and uen in t.data:
        raise ScenarioError(f"{t._key(ned)} and {t._key(uen)}: give one of the two")
    if uen in t.data:
        return np.asarray(frames.ned_from_uen(t.vector(uen, shape)))
    if ned not in t.data:
        raise ScenarioError(f"{t._key(ned)} (or {uen}, Up-East-North) is required")
    return t.vector(ned, shape)


def _wind(t: _Table):
    with t.naming():
        return _wind_model(t)


def _wind_model(t: _Table):
    model = t.choice(
        "model", {"none", "constant", "profile", "linear_shear", "directional_profile"}, "none"
    )
    if model == "none":
        out = wind.NoWind()
    elif model == "constant":
        out = wind.ConstantWind(_wind_vector(t, "velocity", "m_s", (3,)))
    elif model == "profile":
        h = t.vector("altitudes_m", (None,))
        out = wind.WindProfile(h, _wind_vector(t, "velocity", "m_s", (len(h), 3)))
    elif model == "directional_profile":
        h = t.vector("altitudes_m", (None,))
        out = wind.DirectionalWindProfile(
            h,
            t.vector("speed_m_s", (len(h),)),
            t.get("direction_from_deg", 0.0, lo=-360, hi=360) * DEG,
            t.get("scale", 1.0, lo=0),
        )
    else:
        out = wind.LinearShearWind(
            _wind_vector(t, "velocity", "m_s", (3,)),
            _wind_vector(t, "shear", "per_m", (3,)),
            t.get("reference_altitude_m", 0.0),
        )
    t.done()
    return out


def _constant_drag(t):
    return aero.ConstantDrag(t.get("cd", lo=0), t.get("area_m2", lo=0, strict_lo=True))


def _rate_damping(t):
    return aero.RateDamping(
        area=t.get("area_m2", lo=0, strict_lo=True),
        span=t.get("span_m", lo=0, strict_lo=True),
        chord=t.get("chord_m", lo=0, strict_lo=True),
        clp=t.get("clp_per_rad"),
        cmq=t.get("cmq_per_rad"),
        cnr=t.get("cnr_per_rad"),
        v_min=t.get("min_airspeed_m_s", 0.1524, lo=0, strict_lo=True),
        inertial_rate=t.choice("rate", {"air", "inertial"}, "air") == "inertial",
    )


def _knots_deg(t: _Table, key: str, lo: float, hi: float) -> np.ndarray:
    """Knots given in degrees [rad], checked as given (the model would show radians)."""
    deg = t.vector(key, (None,), lo=lo, hi=hi)
    with t.naming():
        check_knots(key, deg)
    return deg * DEG


def _axisymmetric(t):
    mach = t.vector("mach", (None,))
    alpha = _knots_deg(t, "alpha_total_deg", 0, 180)
    shape = (len(mach), len(alpha))
    return aero.AxisymmetricTables(
        mach=mach,
        alpha_total=alpha,
        ca=t.vector("ca", shape),
        cn=t.vector("cn", shape),
        x_cp=t.vector("x_cp_m", (len(mach),)),
        area=t.get("area_m2", lo=0, strict_lo=True),
    )


def _wind_axis(t):
    alpha = _knots_deg(t, "alpha_deg", -180, 180)
    beta = _knots_deg(t, "beta_deg", -90, 90)
    mach = t.vector("mach", (None,))
    shape = (len(alpha), len(beta), len(mach))
    names = ("cl", "cd", "cy", "cll", "cm", "cn")
    return aero.WindAxisTables(
        alpha,
        beta,
        mach,
        *(t.vector(n, shape) for n in names),
        area=t.get("area_m2", lo=0, strict_lo=True),
        span=t.get("span_m", lo=0, strict_lo=True),
        chord=t.get("chord_m", lo=0, strict_lo=True),
        r_ref=t.vector("reference_point_m", (3,), (0.0, 0.0, 0.0)),
    )


_AERO: dict[str, Callable] = {
    "constant_drag": _constant_drag,
    "rate_damping": _rate_damping,
    "axisymmetric": _axisymmetric,
    "wind_axis": _wind_axis,
}


def _aero_table(t: _Table):
    kind = t.choice("type", set(_AERO))
    with t.naming():
        model = _AERO[kind](t)
    t.done()
    return model


def _vehicle(t: _Table):
    t.choice("type", {"rigid_body"}, "rigid_body")
    mass = t.get("mass_kg", lo=0, strict_lo=True)
    try:
        ndim = np.ndim(np.asarray(t.data.get("inertia_kg_m2", []), dtype=float))
    except (TypeError, ValueError):
        ndim = 1  # not numbers: t.vector names the key and the value
    shape = (3, 3) if ndim == 2 else (3,)
    inertia = t.vector("inertia_kg_m2", shape)
    cg = t.vector("cg_m", (3,), (0.0, 0.0, 0.0))
    parts = []
    for part in t.tables("aero"):
        parts.append(_aero_table(part))
    model = (
        aero.NoAerodynamics()
        if not parts
        else (parts[0] if len(parts) == 1 else aero.CompositeAerodynamics(*parts))
    )
    t.done()
    try:
        return RigidBody(mass, inertia, model, cg)
    except ValueError as err:
        raise ScenarioError(f"vehicle: {err}") from err


def _initial(t: _Table, env: Environment, mass: float, t0: float, ground=None):
    """The initial state; `ground`: the altitude [m] of a ground-impact event, if any."""
    lat = t.get("latitude_deg", lo=-90, hi=90) * DEG
    lon = t.get("longitude_deg", lo=-360, hi=360) * DEG
    h = t.get("altitude_m", lo=-1e4, hi=1e8)
    v_ned = t.vector("velocity_ned_m_s", (3,), (0.0, 0.0, 0.0))
    # The impact is a crossing of the ground from above: a flight that starts below it, or
    # on it and not climbing, would fly on underground with the event never happening.
    if ground is not None and (h < ground or (h == ground and not v_ned[2] < 0)):
        raise ScenarioError(
            f"{t._key('altitude_m')} = {h} is {'below' if h < ground else 'at'} the ground of "
            f"the ground_impact event ({ground} m){'' if h < ground else ' and not climbing'}: "
            "the impact could not be detected. Start above the ground, or on it climbing "
            "(velocity_ned_m_s down component < 0), or leave ground_impact out of "
            "simulation.events"
        )
    y0 = initial_state(
        env,
        latitude=lat,
        longitude=lon,
        altitude=h,
        mass=mass,
        velocity_ned=v_ned,
        euler_ned=t.vector("euler_ned_deg", (3,), (0.0, 0.0, 0.0)) * DEG,
        body_rates=t.vector("body_rates_deg_s", (3,), (0.0, 0.0, 0.0)) * DEG,
        rates_relative_to=t.choice("rates_relative_to", {"inertial", "earth"}, "inertial"),
        t0=t0,
    )
    t.done()
    return y0


def parse_scenario(data: dict, name: str = "scenario") -> Scenario:
    """A `Scenario` from a parsed TOML document (see the module docstring)."""
    top = _Table(data, "")
    title = top.text("title", name)
    sim = top.table("simulation")
    t0 = sim.get("t_start_s", 0.0)
    t1 = sim.get("t_final_s", lo=t0, strict_lo=True)
    step = sim.get("output_step_s", 0.1, lo=0, strict_lo=True)
    solver = sim.choice("solver", set(SOLVERS) - {"euler", "heun"}, "tsit5")
    tol = Tolerance().scaled(sim.get("tolerance_scale", 1.0, lo=0, strict_lo=True))
    step_control = sim.choice("step_control", set(STEP_CONTROLS), "integral")
    max_steps = sim.integer("max_steps", 16384, lo=1, hi=MAX_STEPS)
    sim.used.add("events")
    event_names = sim.data.get("events", ["ground_impact"])
    known = {
        "ground_impact": GroundImpact,
        "apogee": Apogee,
        "apogee_terminal": lambda: Apogee(terminal=True),
    }
    if not isinstance(event_names, list) or any(
        not isinstance(e, str) or e not in known for e in event_names
    ):
        raise ScenarioError(f"simulation.events = {event_names!r}: allowed items {sorted(known)}")
    # "apogee" and "apogee_terminal" are one event (named apogee), terminal or not.
    named = [known[e]().name for e in event_names]
    if len(set(named)) != len(named):
        raise ScenarioError(
            f"simulation.events = {event_names!r}: each event at most once "
            "('apogee' and 'apogee_terminal' are the same event)"
        )
    insertion = sim.get("target_orbit_altitude_m", None, lo=0)
    sim.done()
    preset, shape, rate = _earth(top.table("earth"))
    env = Environment(
        shape=shape,
        omega=rate,
        gravity=_gravity(top.table("gravity"), preset, isinstance(shape, FlatEarth)),
        atmosphere=_atmosphere(top.table("atmosphere")),
        wind=_wind(top.table("wind")),
    )
    vehicle_table = top.table("vehicle")
    events = tuple(known[e]() for e in event_names)
    if insertion is not None:
        # Cut-off at the energy of a circular orbit at this altitude above the equator.
        events += (OrbitInsertion(WGS84_A + insertion, float(env.gravity.mu)),)
    site = None
    if vehicle_table.data.get("type") == "launch_vehicle":
        site = parse_launch_site(top.table("launch_site"))
        normal = site.plane_normal_i(env, t0)
        vehicle = parse_launch_vehicle(vehicle_table, _aero_table, normal, float(env.omega))
        try:
            y0 = site.initial_state(env, vehicle, t0)
        except ValueError as err:
            raise ScenarioError(f"launch_site: {err}") from err
        events = (site.tower_clear(), *events)
    elif vehicle_table.data.get("type") == "rocket":
        vehicle = parse_rocket(vehicle_table)
        site = parse_rail_site(top.table("launch_site"))
        try:
            y0 = site.initial_state(env, vehicle, t0)
        except ValueError as err:
            raise ScenarioError(f"launch_site: {err}") from err
    else:
        vehicle = _vehicle(vehicle_table)
        ground = next((e.altitude for e in events if isinstance(e, GroundImpact)), None)
        y0 = _initial(top.table("initial"), env, float(vehicle.mass), t0, ground)
    top.done()
    try:
        ts = output_grid(t0, t1, step, where="simulation.output_step_s")
    except ValueError as err:
        raise ScenarioError(str(err)) from err
    return Scenario(
        name=name,
        title=title,
        vehicle=vehicle,
        env=env,
        y0=y0,
        t0=t0,
        t1=t1,
        ts=ts,
        solver=solver,
        tolerance=tol,
        max_steps=max_steps,
        events=events,
        site=site,
        step_control=step_control,
    )


def load_scenario(path) -> Scenario:
    """Read and validate a scenario TOML file."""
    path = pathlib.Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from err
    try:
        return parse_scenario(data, name=path.stem)
    except ScenarioError as err:
        raise ScenarioError(f"{path}: {err}") from err
