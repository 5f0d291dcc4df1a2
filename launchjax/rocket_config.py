"""Rocket data files: the [vehicle] (type = "rocket") and [launch_site] tables of a scenario.

[vehicle]
type = "rocket"
dry_mass_kg, dry_cg_m, dry_inertia_kg_m2 = [axial, lateral, lateral]   (without the motor)
rail_button_m                  forward rail button, body x (default: at the nozzle)
[vehicle.motor]
eng_file                       a RASP .eng file: a name in launchjax/data/motors/ or a path
propellant_mass_kg, dry_mass_kg                 (default: the file's)
nozzle_position_m, nozzle_radius_m, dry_cg_m, dry_inertia_kg_m2, propellant_cg_m,
propellant_inertia_kg_m2       (body x [m]; (axial, lateral, lateral) [kg m^2], see `motor`)
[vehicle.aero]
area_m2, drag_mach, cd_power_off, cd_power_on (default: power off), drag_scale = 1,
lift_mach
[[vehicle.aero.surfaces]]      name, x_cp_m, cn_alpha_per_rad (a number, or one per lift_mach)

[launch_site]  latitude_deg, longitude_deg, altitude_m (CG at ignition), rail_length_m,
               inclination_deg (default 90), heading_deg (default 0)

Positions are body x coordinates [m] along the axis towards the nose from the rocket's
reference point (RocketPy's "tail_to_nose" coordinates as they are).
"""

from __future__ import annotations

import importlib.resources
import pathlib

import numpy as np

from launchjax._toml import ScenarioError, Table
from launchjax.constants import DEG
from launchjax.motor import EngError, SolidMotor, read_eng
from launchjax.rocket import RailLaunchSite, Rocket, RocketAerodynamics

__all__ = ["builtin_motors", "parse_rocket", "parse_rail_site"]


def builtin_motors() -> dict[str, pathlib.Path]:
    """Built-in motor file name -> path (launchjax/data/motors/*.eng)."""
    root = importlib.resources.files("launchjax") / "data" / "motors"
    return {p.name: pathlib.Path(str(p)) for p in root.iterdir() if p.name.endswith(".eng")}


def _eng(t: Table):
    name = t.text("eng_file")
    if not name:
        raise ScenarioError(f"{t.path}.eng_file is required (a .eng file name or path)")
    path = builtin_motors().get(name, pathlib.Path(name))
    if not path.is_file():
        known = ", ".join(sorted(builtin_motors()))
        raise ScenarioError(
            f"{t.path}.eng_file = {name!r}: no such file (built-in motors: {known})"
        )
    try:
        return read_eng(path)
    except EngError as err:
        raise ScenarioError(f"{t.path}.eng_file: {err}") from err


def _motor(t: Table) -> SolidMotor:
    eng = _eng(t)
    prop = t.get("propellant_mass_kg", eng.propellant_mass, lo=0, strict_lo=True)
    dry = t.get("dry_mass_kg", eng.total_mass - eng.propellant_mass, lo=0)
    zero3 = (0.0, 0.0, 0.0)
    geometry = dict(
        nozzle_position=t.get("nozzle_position_m", 0.0),
        nozzle_radius=t.get("nozzle_radius_m", 0.0, lo=0),
        dry_cg=t.get("dry_cg_m", 0.0),
        dry_inertia=t.vector("dry_inertia_kg_m2", (3,), zero3),
        propellant_cg=t.get("propellant_cg_m", 0.0),
        propellant_inertia=t.vector("propellant_inertia_kg_m2", (3,), zero3),
    )
    t.done()
    with t.naming():
        return SolidMotor.from_eng(eng, propellant_mass=prop, dry_mass=dry, **geometry)


def _aero(t: Table) -> RocketAerodynamics:
    mach = t.vector("drag_mach", (None,))
    off = t.vector("cd_power_off", (len(mach),))
    on = t.vector("cd_power_on", (len(mach),), off)
    lift_mach = t.vector("lift_mach", (None,), (0.0, 1.0))
    x_cp, cn = [], []
    for s in t.tables("surfaces"):
        s.text("name")
        x_cp.append(s.get("x_cp_m"))
        raw = s.data.get("cn_alpha_per_rad")
        if isinstance(raw, list):
            cn.append(s.vector("cn_alpha_per_rad", (len(lift_mach),)))
        else:
            cn.append(np.full(len(lift_mach), s.get("cn_alpha_per_rad")))
        s.done()
    area = t.get("area_m2", lo=0, strict_lo=True)
    scale = t.get("drag_scale", 1.0, lo=0)
    t.done()
    with t.naming():
        return RocketAerodynamics(
            area,
            mach,
            off,
            on,
            lift_mach=lift_mach,
            cn_alpha=np.reshape(cn, (len(x_cp), len(lift_mach))),
            x_cp=x_cp,
            drag_scale=scale,
        )


def parse_rocket(t: Table) -> Rocket:
    """A `Rocket` from its [vehicle] table (type = "rocket")."""
    t.choice("type", {"rocket"})
    dry_mass = t.get("dry_mass_kg", lo=0, strict_lo=True)
    dry_cg = t.get("dry_cg_m", 0.0)
    inertia = t.vector("dry_inertia_kg_m2", (3,))
    motor = _motor(t.table("motor"))
    aero = _aero(t.table("aero"))
    button = t.get("rail_button_m", None)
    t.done()
    with t.naming():
        return Rocket(motor, dry_mass, dry_cg, inertia, aero, rail_button=button)


def parse_rail_site(t: Table) -> RailLaunchSite:
    """A `RailLaunchSite` from a [launch_site] table with a rail."""
    site = RailLaunchSite(
        latitude=t.get("latitude_deg", lo=-90, hi=90) * DEG,
        longitude=t.get("longitude_deg", lo=-360, hi=360) * DEG,
        altitude=t.get("altitude_m", 0.0, lo=-500, hi=9000),
        rail_length=t.get("rail_length_m", lo=0, strict_lo=True, hi=100),
        heading=t.get("heading_deg", 0.0, lo=-360, hi=360) * DEG,
        inclination=t.get("inclination_deg", 90.0, lo=0, strict_lo=True, hi=90) * DEG,
    )
    t.done()
    return site
