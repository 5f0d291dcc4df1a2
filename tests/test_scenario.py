"""Scenario files: the built-in scenarios fly, bad files fail with messages that say why,
and the `launchjax run` command writes results that numpy/pandas/scipy open."""

import copy
import json
import pathlib
import tomllib

import numpy as np
import pytest

from launchjax import cli
from launchjax.scenario import ScenarioError, load_scenario, parse_scenario

BUILTIN = cli.builtin_scenarios()
NESC = [f"nesc_{i:02d}" for i in range(1, 11)]
FLOWN_IN_FULL = {
    # built-in scenario: (the test file that loads it and flies it whole, how it names it);
    # checked below, so that no built-in is compiled twice in two processes just to fly
    "falcon9_ft": ("test_guidance_control.py", '"falcon9_ft"'),
    "falcon9_ft_2stage": ("test_orbit_insertion.py", '"falcon9_ft_2stage"'),
    "rocketpy_shared": ("test_rocket.py", '"rocketpy_shared"'),
    **{name: ("test_validate.py", "validate.load_case(case)") for name in NESC},
}


def test_all_ten_nesc_atmospheric_cases_are_built_in():
    assert set(NESC) <= set(BUILTIN)
    for name in NESC:
        scenario = load_scenario(BUILTIN[name])
        assert scenario.title.startswith(f"NESC check case {name[-2:]}:"), scenario.title
        assert scenario.t1 == 30.0 and len(scenario.ts) == 301


def test_every_builtin_scenario_is_flown_in_full_by_a_test():
    assert set(FLOWN_IN_FULL) == set(BUILTIN)
    here = pathlib.Path(__file__).parent
    for name, (file, marker) in FLOWN_IN_FULL.items():
        assert marker in (here / file).read_text(), (name, file)


def test_nesc_scenarios_express_their_earth_and_wind():
    from launchjax import gravity, wind
    from launchjax.constants import NESC_OMEGA

    s = {n: load_scenario(BUILTIN[n]) for n in ("nesc_04", "nesc_05", "nesc_07", "nesc_08")}
    for n in ("nesc_04", "nesc_05"):
        assert isinstance(s[n].env.gravity, gravity.PointMassGravity)
        assert float(s[n].env.shape.ellipsoid.f) == 0.0
        assert float(s[n].env.shape.ellipsoid.a) == pytest.approx(6371007.1809)
    assert s["nesc_04"].env.omega == 0.0 and s["nesc_05"].env.omega == NESC_OMEGA
    assert isinstance(s["nesc_07"].env.wind, wind.ConstantWind)
    shear = s["nesc_08"].env.wind
    assert isinstance(shear, wind.LinearShearWind)
    np.testing.assert_allclose(shear.velocity_ned(0.0), [0.0, -20.0 * 0.3048, 0.0], atol=1e-12)
    np.testing.assert_allclose(shear.velocity_ned(9144.0), [0.0, 70.0 * 0.3048, 0.0])


# --- error messages -----------------------------------------------------------------------

BASE = tomllib.loads(
    """
[simulation]
t_final_s = 1.0
[earth]
preset = "nesc"
[vehicle]
mass_kg = 1.0
inertia_kg_m2 = [1.0, 1.0, 1.0]
[[vehicle.aero]]
type = "constant_drag"
cd = 0.1
area_m2 = 0.01
[initial]
latitude_deg = 0.0
longitude_deg = 0.0
altitude_m = 1000.0
"""
)


def _set(path, value):
    data = copy.deepcopy(BASE)
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node.setdefault(k, {})
    node[keys[-1]] = value
    return data


ERRORS = {
    # kind: (key path, value, substrings the message must contain)
    "unknown key": ("simulation.t_final", 30.0, ["simulation.t_final", "30.0", "t_final_s"]),
    "wrong type": ("simulation.t_final_s", "30", ["simulation.t_final_s", "'30'", "number"]),
    "out of range": ("initial.latitude_deg", 91.0, ["initial.latitude_deg", "91.0", "<= 90"]),
    "below range": ("vehicle.mass_kg", -2.0, ["vehicle.mass_kg", "-2.0", "> 0"]),
    "bad choice": ("earth.shape", "cube", ["earth.shape", "'cube'", "'sphere'", "'wgs84'"]),
    "bad aero type": (
        "vehicle.aero.0.type",
        "magic",
        ["vehicle.aero[0].type", "'magic'", "'constant_drag'"],
    ),
    "array shape": (
        "initial.velocity_ned_m_s",
        [1.0, 2.0],
        ["initial.velocity_ned_m_s", "[1.0, 2.0]", "(2,)", "must be a 3 array"],
    ),
    "array of text": (
        "vehicle.inertia_kg_m2",
        ["a", 1.0, 1.0],
        ["vehicle.inertia_kg_m2", "'a'", "numbers"],
    ),
    # Keys that would be ignored or wrong with the rest of the file (before: accepted).
    "radius of WGS 84": ("earth.radius_m", 6.4e6, ["earth.radius_m", "'sphere' or 'flat'"]),
    "uniform gravity on a round Earth": (
        "gravity.model",
        "uniform",
        ["gravity.model = 'uniform'", "earth.shape = 'flat'"],
    ),
    "NESC preset with WGS 84's zonal terms": (
        "gravity.model",
        "zonal",
        ["gravity.model = 'zonal'", "earth.preset = 'nesc'", "gravity.j"],
    ),
    "fractional count": (
        "simulation.max_steps",
        100.5,
        ["simulation.max_steps", "100.5", "whole number"],
    ),
    "bad event": (
        "simulation.events",
        ["landing"],
        ["simulation.events", "'landing'", "ground_impact"],
    ),
    "bad step control": (
        "simulation.step_control",
        "pid",
        ["simulation.step_control", "'pid'", "['integral', 'pi']"],
    ),
}


ERRORS |= {
    # Found by a review of bad input (twenty-ninth session): each flew, crashed with a
    # traceback from deep inside, or was read and then ignored.
    "a list for a choice": (
        "simulation.solver",
        ["tsit5"],
        ["simulation.solver", "['tsit5']", "'tsit5'"],
    ),  # before: TypeError: unhashable type: 'list'
    "a list among the events": (
        "simulation.events",
        [["apogee"]],
        ["simulation.events", "allowed items"],
    ),
    "an event twice": (
        "simulation.events",
        ["ground_impact", "apogee", "apogee_terminal"],
        ["simulation.events", "at most once"],
    ),  # before: a traceback from simulate's check
    "max_steps past the solver's counter": (
        "simulation.max_steps",
        2**63 - 1,
        ["simulation.max_steps", "9223372036854775807", "<= 100000000"],
    ),  # before: an OverflowError from diffrax's loop
    "an output grid too fine": (
        "simulation.output_step_s",
        1e-9,
        ["simulation.output_step_s", "1e-09", "at most 1000000"],
    ),  # before: numpy asked for 7 GB
    "a start below the ground": (
        "initial.altitude_m",
        -1.0,
        ["initial.altitude_m = -1.0", "below the ground", "ground_impact"],
    ),  # before: flew underground, the impact never detected, status ok
    "a start on the ground, not climbing": (
        "initial.altitude_m",
        0.0,
        ["initial.altitude_m = 0.0", "at the ground", "not climbing"],
    ),
}

_AXISYMMETRIC = {
    "type": "axisymmetric",
    "mach": [0.0, 1.0],
    "alpha_total_deg": [0.0, 10.0],
    "ca": [[0.3, 0.3], [0.4, 0.4]],
    "cn": [[0.0, 0.5], [0.0, 0.6]],
    "x_cp_m": [0.0, 0.0],
    "area_m2": 0.01,
}
MULTI_ERRORS = {
    # kind: ({key path: value}, substrings the message must contain)
    "point-mass gravity given a radius": (
        {"gravity.model": "point_mass", "gravity.radius_m": 6.4e6},
        ["unknown key(s) gravity.radius_m"],
    ),  # before: read and unused
    "uniform gravity given mu": (
        {"earth.shape": "flat", "gravity.model": "uniform", "gravity.mu_m3_s2": 4e14},
        ["unknown key(s) gravity.mu_m3_s2"],
    ),
    "aero knots not increasing, in degrees": (
        {"vehicle.aero": [_AXISYMMETRIC | {"alpha_total_deg": [10.0, 0.0]}]},
        ["vehicle.aero[0]", "alpha_total_deg must be strictly increasing", "[10.0, 0.0]"],
    ),  # before: "alpha_total must be ...", no key path, in radians
    "one Mach point": (
        {
            "vehicle.aero": [
                _AXISYMMETRIC
                | {"mach": [0.5], "ca": [[0.3, 0.3]], "cn": [[0.0, 0.5]]}
                | {"x_cp_m": [0.0]}
            ]
        },
        ["vehicle.aero[0]", "mach", "length >= 2"],
    ),
    "total angle of attack beyond 180 deg": (
        {"vehicle.aero": [_AXISYMMETRIC | {"alpha_total_deg": [0.0, 270.0]}]},
        ["vehicle.aero[0].alpha_total_deg = [0.0, 270.0]", "within [0, 180] deg"],
    ),  # before: accepted (a flight's alpha_t never exceeds 180 deg)
    "a negative Mach knot": (
        {"vehicle.aero": [_AXISYMMETRIC | {"mach": [-1.0, 1.0]}]},
        ["vehicle.aero[0]", "mach must lie within [0, inf)"],
    ),
    "a wind profile not increasing": (
        {
            "wind.model": "profile",
            "wind.altitudes_m": [100.0, 0.0],
            "wind.velocity_ned_m_s": [[0.0, 1.0, 0.0], [0.0, 2.0, 0.0]],
        },
        ["wind: ", "strictly increasing"],
    ),
}


def _with(changes: dict):
    data = copy.deepcopy(BASE)
    for path, value in changes.items():
        node = data
        keys = path.split(".")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        node[keys[-1]] = value
    return data


@pytest.mark.parametrize("kind", sorted(ERRORS) + sorted(MULTI_ERRORS))
def test_error_names_key_value_and_what_is_allowed(kind):
    if kind in ERRORS:
        path, value, needles = ERRORS[kind]
        data = _set(path, value)
    else:
        changes, needles = MULTI_ERRORS[kind]
        data = _with(changes)
    with pytest.raises(ScenarioError) as err:
        parse_scenario(data)
    message = str(err.value)
    for needle in needles:
        assert needle in message, f"{needle!r} not in {message!r}"


def test_a_flight_from_the_ground_climbing_is_allowed():
    climbing = _with({"initial.altitude_m": 0.0, "initial.velocity_ned_m_s": [0.0, 10.0, -10.0]})
    assert float(parse_scenario(climbing).y0.m) == 1.0
    # Without the ground-impact event nothing is below the ground.
    assert parse_scenario(_with({"initial.altitude_m": -5.0, "simulation.events": []}))


def test_a_flag_is_true_or_false_not_a_number():
    from launchjax._toml import Table

    for value in (1, 0.0):
        with pytest.raises(ScenarioError, match="flag = "):
            Table({"flag": value}, "t").choice("flag", {True, False}, True)
    assert Table({"flag": False}, "t").choice("flag", {True, False}, True) is False


def test_wind_in_up_east_north_components_is_the_same_wind():
    from launchjax import wind

    for model, ned, uen, extra in (
        ("constant", [3.0, -4.0, -1.5], [1.5, -4.0, 3.0], {}),
        ("profile", [[3.0, 0.0, 0.0], [0.0, 2.0, 1.0]], [[0.0, 0.0, 3.0], [-1.0, 2.0, 0.0]],
         {"altitudes_m": [0.0, 1e4]}),
        ("linear_shear", [3.0, -4.0, -1.5], [1.5, -4.0, 3.0],
         {"shear_uen_per_m": [0.0, 1e-3, 2e-3], "reference_altitude_m": 100.0}),
    ):  # fmt: skip
        table = {"model": model, "velocity_uen_m_s": uen} | extra
        got = parse_scenario(_set("wind", table)).env.wind
        want_table = {"model": model, "velocity_ned_m_s": ned} | extra
        if model == "linear_shear":
            want_table = want_table | {"shear_ned_per_m": [2e-3, 1e-3, 0.0]}
            del want_table["shear_uen_per_m"]
        want = parse_scenario(_set("wind", want_table)).env.wind
        assert type(got) is type(want)
        for h in (0.0, 2.5e3, 2e4):
            np.testing.assert_allclose(got.velocity_ned(h), want.velocity_ned(h), rtol=1e-15)
        assert isinstance(got, wind.AbstractWind)
    both = {"model": "constant", "velocity_uen_m_s": [0.0] * 3, "velocity_ned_m_s": [0.0] * 3}
    with pytest.raises(ScenarioError, match="wind.velocity_ned_m_s and wind.velocity_uen_m_s"):
        parse_scenario(_set("wind", both))
    with pytest.raises(ScenarioError, match="wind.velocity_ned_m_s .or velocity_uen_m_s"):
        parse_scenario(_set("wind", {"model": "constant"}))


def test_base_scenario_is_valid():
    assert parse_scenario(copy.deepcopy(BASE)).t1 == 1.0


def test_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[simulation\n")
    with pytest.raises(ScenarioError, match="bad.toml.*not valid TOML"):
        load_scenario(bad)
    bad.write_text('[simulation]\nt_final_s = 1.0\n[earth]\nshape = "cube"\n')
    with pytest.raises(ScenarioError, match="bad.toml.*earth.shape"):
        load_scenario(bad)


def test_run_refuses_unknown_scenario():
    with pytest.raises(SystemExit, match="nesc_06"):
        cli.main(["run", "no_such_scenario"])


# --- launchjax run ------------------------------------------------------------------------


@pytest.mark.slow
def test_run_command_writes_csv_netcdf_json(tmp_path, capsys):
    assert cli.main(["run", "nesc_01", "-o", str(tmp_path)]) == 0
    assert "status        ok" in capsys.readouterr().out
    csv_path, nc_path, json_path = (tmp_path / f"nesc_01.{ext}" for ext in ("csv", "nc", "json"))
    table = np.genfromtxt(csv_path, delimiter=",", names=True)
    assert table.shape == (301,)
    for column in ("time_s", "altitude_m", "v_d_m_s", "latitude_rad", "qbar_pa", "mach"):
        assert column in table.dtype.names
    np.testing.assert_allclose(table["time_s"][[0, -1]], [0.0, 30.0])
    assert table["altitude_m"][0] == pytest.approx(9144.0)
    # drag-free fall for 30 s from 30 000 ft: the NESC references end at 15 598.90 ft
    assert table["altitude_m"][-1] / 0.3048 == pytest.approx(15598.904, abs=0.01)
    summary = json.loads(json_path.read_text())
    assert summary["status"] == "ok" and summary["t_final_s"] == 30.0
    from scipy.io import netcdf_file

    with netcdf_file(nc_path, "r", mmap=False) as f:
        assert f.variables["altitude_m"].data.shape == (301,)
        # One dimension, time_s, with its coordinate variable (the NetCDF convention that
        # xarray reads as a coordinate: before, a dimension "time" with no coordinate).
        assert f.variables["altitude_m"].dimensions == ("time_s",)
        np.testing.assert_allclose(f.variables["time_s"][:], np.arange(301) * 0.1, atol=1e-12)
    pd = pytest.importorskip("pandas")
    frame = pd.read_csv(csv_path)
    assert len(frame) == 301 and frame["altitude_m"].iloc[0] == pytest.approx(9144.0)


@pytest.mark.parametrize(
    "t0, t1, step, last_two",
    [
        (0.0, 30.0, 0.1, (29.9, 30.0)),
        (0.0, 30.04, 0.1, (30.0, 30.04)),
        (2.0, 3.0, 0.45, (2.9, 3.0)),
    ],
)
def test_the_output_grid_ends_at_the_final_time(t0, t1, step, last_two):
    # Before, the step count was rounded: 30.04 s in 0.1 s steps ended the output at 30.0 s
    # and the flight's last 0.04 s were never saved.
    data = tomllib.loads(cli.builtin_scenarios()["nesc_01"].read_text())
    data["simulation"] |= {"t_start_s": t0, "t_final_s": t1, "output_step_s": step}
    ts = parse_scenario(data).ts
    np.testing.assert_allclose(ts[-2:], last_two, rtol=1e-12)
    assert (
        ts[0] == t0 and np.all(np.diff(ts) > 0) and np.all(np.diff(ts)[:-1] == pytest.approx(step))
    )


@pytest.mark.slow  # one short NESC flight
def test_the_summary_is_of_the_end_of_a_flight_that_an_event_ends():
    from launchjax.summary import summarize

    # NESC case 01's sphere falls from 30 000 ft and hits the ground between two of the
    # 0.5 s output times (about 43.3 s): "final" is the impact state and q-bar, still
    # rising, peaks there (before: the last output row, 0.29 s and 124 m earlier).
    data = tomllib.loads(cli.builtin_scenarios()["nesc_01"].read_text())
    data["simulation"] |= {"t_final_s": 60.0, "output_step_s": 0.5}
    traj = parse_scenario(data).simulate()
    s = summarize(traj)
    assert s["status"] == "event" and s["t_final_s"] % 0.5 > 0.01
    assert s["final"]["time_s"] == s["t_final_s"]
    assert s["final"]["altitude_m"] == pytest.approx(0.0, abs=1e-6)
    speed = float(
        np.linalg.norm(traj.y_final.v_i - np.cross([0, 0, traj.env.omega], traj.y_final.r_i))
    )
    assert s["final"]["speed_earth_m_s"] == pytest.approx(speed, rel=1e-9)
    assert s["max_q"]["t_s"] == s["t_final_s"]
    assert s["max_q"]["qbar_pa"] == pytest.approx(s["final"]["qbar_pa"], rel=1e-12)
    assert s["max_q"]["mach"] == pytest.approx(s["final"]["mach"], rel=1e-12)


@pytest.mark.slow  # one NESC flight's compile
def test_the_summary_of_a_flight_that_never_left_its_start():
    # A body of 1e-300 kg: the solver never accepts a step, and the flight ends at t0 with
    # no output row (before: summarize raised "zero-size array to reduction operation").
    import dataclasses

    import equinox as eqx
    import jax.numpy as jnp

    from launchjax.summary import format_summary, summarize

    scenario = load_scenario(BUILTIN["nesc_06"])
    y0 = eqx.tree_at(lambda y: y.m, scenario.y0, jnp.asarray(1e-300))
    traj = dataclasses.replace(scenario, y0=y0, max_steps=64).simulate()
    assert traj.status_name() == "max_steps" and not np.any(np.asarray(traj.valid))
    summary = summarize(traj)
    assert summary["t_final_s"] == 0.0 and summary["max_q"]["t_s"] == 0.0
    assert summary["final"]["altitude_m"] == pytest.approx(9144.0, abs=1.0)
    assert "max_steps" in format_summary(summary)
