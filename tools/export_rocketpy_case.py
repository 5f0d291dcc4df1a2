"""The shared launchjax / RocketPy case, and how its scenario file was made.

`CASE` below is the one definition of the case both tools fly: a Calisto-like single-stage
rocket (RocketPy's documented example rocket: its masses, inertias, nose, fins, tail, rail
buttons and launch from Spaceport America) with the made-up LJ-M1650 motor
(`launchjax/data/motors/LJ_M1650.eng`, read by both tools), made-up but plausible power-on and
power-off drag curves, fins without cant, no wind, RocketPy's standard atmosphere and
Somigliana gravity (launchjax: US 1976 and WGS 84 J2-J4 gravity on the rotating ellipsoid).

`build_rocketpy()` builds the RocketPy objects from it; `python tools/export_rocketpy_case.py`
writes `launchjax/data/scenarios/rocketpy_shared.toml` from the same numbers, with what
launchjax cannot compute itself exported from RocketPy: each aerodynamic surface's
normal-force slope CN_alpha(Mach) (Barrowman, as RocketPy evaluates it, on `LIFT_MACH`) and
centre of pressure, and the propellant's inertia at ignition (RocketPy's grain model). Grain
density is chosen so that RocketPy's grains hold the .eng file's propellant mass.
`--check` only compares the file with what would be written (exit status 1 if it differs).
launchjax itself does not need RocketPy: the tables live in the TOML file.

    .venv/bin/python tools/export_rocketpy_case.py [--check]
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
ENG_FILE = ROOT / "launchjax" / "data" / "motors" / "LJ_M1650.eng"
SCENARIO_FILE = ROOT / "launchjax" / "data" / "scenarios" / "rocketpy_shared.toml"

CASE = {
    # Spaceport America, as in RocketPy's Calisto example; rail 5.2 m, 85 deg, heading north.
    "site": dict(latitude_deg=32.990254, longitude_deg=-106.974998, elevation_m=1400.0),
    "rail": dict(length_m=5.2, inclination_deg=85.0, heading_deg=0.0),
    # Rocket without motor; RocketPy coordinates "tail_to_nose" (= launchjax body x) [m].
    "rocket": dict(
        radius_m=0.0635,
        mass_kg=14.426,
        inertia_kg_m2=(6.321, 6.321, 0.034),  # RocketPy order (I_11, I_22, I_33 axial)
        cg_m=0.0,
        upper_button_m=0.0818,
        lower_button_m=-0.6182,
        button_angle_deg=45.0,
    ),
    # Motor: RocketPy coordinates "nozzle_to_combustion_chamber" from the nozzle exit.
    "motor": dict(
        position_m=-1.255,
        dry_mass_kg=1.815,
        dry_inertia_kg_m2=(0.125, 0.125, 0.002),
        dry_cg_m=0.317,
        nozzle_radius_m=0.033,
        throat_radius_m=0.011,
        grain_number=5,
        grain_outer_radius_m=0.033,
        grain_initial_inner_radius_m=0.015,
        grain_initial_height_m=0.120,
        grain_separation_m=0.005,
        grains_cg_m=0.397,
    ),
    "nose": dict(length_m=0.55829, kind="vonKarman", position_m=1.278),
    "fins": dict(n=4, root_chord_m=0.120, tip_chord_m=0.060, span_m=0.110, position_m=-1.04956),
    "tail": dict(top_radius_m=0.0635, bottom_radius_m=0.0435, length_m=0.060, position_m=-1.194656),
    # Made-up but plausible drag curves of a 127 mm, 2.6 m finned rocket (not measured).
    "drag": dict(
        mach=(0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2,
              1.5, 2.0),
        power_off=(0.46, 0.45, 0.44, 0.43, 0.43, 0.43, 0.44, 0.45, 0.48, 0.51, 0.55, 0.60, 0.65,
                   0.67, 0.67, 0.65, 0.57, 0.48),
        power_on=(0.41, 0.40, 0.39, 0.38, 0.38, 0.38, 0.39, 0.40, 0.43, 0.46, 0.50, 0.55, 0.60,
                  0.62, 0.62, 0.60, 0.52, 0.43),
    ),
}  # fmt: skip

LIFT_MACH = tuple(np.round(np.arange(0.0, 1.5001, 0.05), 3))
"""Mach knots on which the surfaces' CN_alpha are exported (the flight stays below ~0.9)."""


def propellant_mass() -> float:
    """The .eng file's propellant mass [kg]."""
    from launchjax.motor import read_eng

    return read_eng(ENG_FILE).propellant_mass


def build_environment(case: dict = CASE):
    """RocketPy `Environment` of the case: standard atmosphere, Somigliana gravity, no wind."""
    from rocketpy import Environment

    site = case["site"]
    lat, lon, elevation = site["latitude_deg"], site["longitude_deg"], site["elevation_m"]
    return Environment(latitude=lat, longitude=lon, elevation=elevation)


def build_motor(case: dict = CASE):
    """RocketPy `SolidMotor` of the case (the .eng file; grains holding its propellant mass)."""
    from rocketpy import SolidMotor

    m = case["motor"]
    grain_volume = (
        np.pi
        * (m["grain_outer_radius_m"] ** 2 - m["grain_initial_inner_radius_m"] ** 2)
        * m["grain_initial_height_m"]
    )
    return SolidMotor(
        thrust_source=str(ENG_FILE),
        dry_mass=m["dry_mass_kg"],
        dry_inertia=m["dry_inertia_kg_m2"],
        nozzle_radius=m["nozzle_radius_m"],
        grain_number=m["grain_number"],
        grain_density=propellant_mass() / (m["grain_number"] * grain_volume),
        grain_outer_radius=m["grain_outer_radius_m"],
        grain_initial_inner_radius=m["grain_initial_inner_radius_m"],
        grain_initial_height=m["grain_initial_height_m"],
        grain_separation=m["grain_separation_m"],
        grains_center_of_mass_position=m["grains_cg_m"],
        center_of_dry_mass_position=m["dry_cg_m"],
        nozzle_position=0.0,
        throat_radius=m["throat_radius_m"],
        interpolation_method="linear",
        coordinate_system_orientation="nozzle_to_combustion_chamber",
    )


def build_rocket(case: dict = CASE, motor=None, mass_factor: float = 1.0, drag_factor=1.0):
    """RocketPy `Rocket` of the case with `motor` (default `build_motor(case)`); its mass
    without motor times `mass_factor` and both drag curves times `drag_factor` (dispersions).
    """
    from rocketpy import Function, Rocket

    r, drag = case["rocket"], case["drag"]
    motor = build_motor(case) if motor is None else motor

    def curve(values):
        pairs = [[x, drag_factor * y] for x, y in zip(drag["mach"], values)]
        return Function(pairs, "Mach", "Cd", interpolation="linear", extrapolation="constant")

    rocket = Rocket(
        radius=r["radius_m"],
        mass=r["mass_kg"] * mass_factor,
        inertia=r["inertia_kg_m2"],
        power_off_drag=curve(drag["power_off"]),
        power_on_drag=curve(drag["power_on"]),
        center_of_mass_without_motor=r["cg_m"],
        coordinate_system_orientation="tail_to_nose",
    )
    rocket.set_rail_buttons(r["upper_button_m"], r["lower_button_m"], r["button_angle_deg"])
    rocket.add_motor(motor, position=case["motor"]["position_m"])
    nose, fins, tail = case["nose"], case["fins"], case["tail"]
    rocket.add_nose(length=nose["length_m"], kind=nose["kind"], position=nose["position_m"])
    rocket.add_trapezoidal_fins(
        n=fins["n"],
        root_chord=fins["root_chord_m"],
        tip_chord=fins["tip_chord_m"],
        span=fins["span_m"],
        position=fins["position_m"],
        cant_angle=0.0,
    )
    rocket.add_tail(
        top_radius=tail["top_radius_m"],
        bottom_radius=tail["bottom_radius_m"],
        length=tail["length_m"],
        position=tail["position_m"],
    )
    return rocket


def flight_kwargs(case: dict = CASE) -> dict:
    """RocketPy `Flight` keywords of the case: the rail, and the end at apogee."""
    rail = case["rail"]
    return dict(
        rail_length=rail["length_m"],
        inclination=rail["inclination_deg"],
        heading=rail["heading_deg"],
        terminate_on_apogee=True,
    )


def build_rocketpy(case: dict = CASE):
    """(Environment, Rocket, Flight keyword arguments) of the case in RocketPy."""
    return build_environment(case), build_rocket(case), flight_kwargs(case)


def fly_rocketpy(case: dict = CASE, **overrides):
    """A RocketPy `Flight` of the case to apogee (keyword overrides go to `Flight`)."""
    from rocketpy import Flight

    env, rocket, kwargs = build_rocketpy(case)
    return Flight(rocket=rocket, environment=env, **(kwargs | overrides))


def export_surfaces(rocket) -> list[dict]:
    """Each aerodynamic surface: name, CP (body x [m]) and CN_alpha on LIFT_MACH [1/rad]."""
    out = []
    for surface, _ in rocket.aerodynamic_surfaces:
        cp = rocket.surfaces_cp_to_cdm[surface].z + rocket.center_of_dry_mass_position
        scale = (surface.rocket_radius / rocket.radius) ** 2
        cn = [float(scale * surface.clalpha.get_value(x)) for x in LIFT_MACH]
        out.append(dict(name=surface.name, x_cp=float(cp), cn_alpha=cn))
    return out


def _list(values, fmt="{:.6g}", per_line=8, indent="  "):
    items = [fmt.format(v) for v in values]
    if len(items) <= per_line:
        return "[" + ", ".join(items) + "]"
    rows = [", ".join(items[i : i + per_line]) for i in range(0, len(items), per_line)]
    return "[\n" + ",\n".join(indent + row for row in rows) + ",\n]"


def scenario_text(case: dict, rocket) -> str:
    """The launchjax scenario TOML of the case (`rocket`: the RocketPy rocket, for exports)."""
    site, rail, r, m, drag = case["site"], case["rail"], case["rocket"], case["motor"], case["drag"]
    motor = rocket.motor
    position = m["position_m"]
    prop_axial = float(motor.propellant_I_33.get_value(0.0))
    prop_lateral = float(motor.propellant_I_11.get_value(0.0))
    i11, _, i33 = r["inertia_kg_m2"]
    mi11, _, mi33 = m["dry_inertia_kg_m2"]
    lines = [
        'title = "Calisto-like rocket, LJ-M1650 motor, 5.2 m rail at 85 deg: to apogee '
        '(shared case with RocketPy)"',
        "# Generated by tools/export_rocketpy_case.py from its CASE (edit that, then rerun it):",
        "# RocketPy's Calisto example rocket (masses, inertias, nose, fins without cant, tail,",
        "# rail buttons, Spaceport America) with the made-up LJ-M1650 motor and made-up drag",
        "# curves; the surfaces' CN_alpha(Mach) and centres of pressure (Barrowman) and the",
        f"# propellant inertia are exported from RocketPy {_rocketpy_version()}.",
        "# Environment: no wind, US 1976 (RocketPy: its ISA), WGS 84 J2-J4 gravity on the rotating",
        "# ellipsoid (RocketPy: Somigliana normal gravity over a flat Earth, with Coriolis).",
        "",
        "[simulation]",
        "t_final_s = 60.0",
        "output_step_s = 0.05",
        "tolerance_scale = 1000.0  # 3 mm of apogee (152 steps); 1 m is the model difference",
        'events = ["apogee_terminal"]',
        "",
        "[launch_site]",
        f"latitude_deg = {site['latitude_deg']}",
        f"longitude_deg = {site['longitude_deg']}",
        f"altitude_m = {site['elevation_m']}  # CG at ignition (RocketPy: the centre of dry mass)",
        f"rail_length_m = {rail['length_m']}",
        f"inclination_deg = {rail['inclination_deg']}",
        f"heading_deg = {rail['heading_deg']}",
        "",
        "[vehicle]",
        'type = "rocket"',
        f"dry_mass_kg = {r['mass_kg']}  # without the motor",
        f"dry_cg_m = {r['cg_m']}",
        f"dry_inertia_kg_m2 = [{i33}, {i11}, {i11}]  # axial, lateral, lateral",
        f"rail_button_m = {r['upper_button_m']}  # forward (upper) button",
        "",
        "[vehicle.motor]",
        'eng_file = "LJ_M1650.eng"',
        f"dry_mass_kg = {m['dry_mass_kg']}",
        f"nozzle_position_m = {position}",
        f"nozzle_radius_m = {m['nozzle_radius_m']}",
        f"dry_cg_m = {position + m['dry_cg_m']:.6g}",
        f"dry_inertia_kg_m2 = [{mi33}, {mi11}, {mi11}]",
        f"propellant_cg_m = {position + m['grains_cg_m']:.6g}",
        f"propellant_inertia_kg_m2 = [{prop_axial:.6g}, {prop_lateral:.6g}, {prop_lateral:.6g}]",
        "",
        "[vehicle.aero]",
        f"area_m2 = {np.pi * r['radius_m'] ** 2:.9g}",
        f"drag_mach = {_list(drag['mach'], '{:g}', per_line=18)}",
        f"cd_power_off = {_list(drag['power_off'], '{:g}', per_line=18)}",
        f"cd_power_on = {_list(drag['power_on'], '{:g}', per_line=18)}",
        f"lift_mach = {_list(LIFT_MACH, '{:g}', per_line=16)}",
    ]
    for s in export_surfaces(rocket):
        cn = s["cn_alpha"]
        value = f"{cn[0]:.6g}" if np.ptp(cn) == 0 else _list(cn, "{:.6g}", per_line=8)
        lines += [
            "",
            "[[vehicle.aero.surfaces]]",
            f'name = "{s["name"]}"',
            f"x_cp_m = {s['x_cp']:.6g}",
            f"cn_alpha_per_rad = {value}",
        ]
    return "\n".join(lines) + "\n"


def _rocketpy_version() -> str:
    from importlib.metadata import version

    return version("rocketpy")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="compare only; exit 1 if it differs")
    args = parser.parse_args(argv)
    _, rocket, _ = build_rocketpy(CASE)
    text = scenario_text(CASE, rocket)
    if args.check:
        same = SCENARIO_FILE.exists() and SCENARIO_FILE.read_text() == text
        print(f"{SCENARIO_FILE}: {'up to date' if same else 'differs from the export'}")
        return 0 if same else 1
    SCENARIO_FILE.write_text(text)
    print(f"wrote {SCENARIO_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
