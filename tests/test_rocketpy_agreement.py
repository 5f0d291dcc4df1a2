"""Acceptance: launchjax and RocketPy fly the shared case (`rocketpy_shared`) alike.

Both fly the case of `tools/export_rocketpy_case.py` (Calisto-like rocket, LJ-M1650 .eng
motor, 5.2 m rail at 85 deg, no wind, standard atmosphere) to apogee: RocketPy with its
defaults (LSODA, rtol 1e-6), launchjax its scenario file. The margins are RocketPy's own
acceptance margins, from its tests against flight data (RocketPy-Team/RocketPy,
tests/acceptance/test_ndrt_2020_rocket.py and test_bella_lui_rocket.py): apogee within 1.5 %
(of the height above the launch site), apogee time within 2 %, maximum speed within 6 %.
Measured on this case (RocketPy 1.13.0): 1.0 m of apogee (0.03 % of 3.45 km), 4 ms of apogee
time, 0.005 m/s of maximum speed; the tighter bounds below (0.1 %) guard that.

The scenario file must also be what the export script writes from its `CASE` today.
"""

import pathlib

import pytest

import launchjax as lj
from benchmarks.rocketpy_compare import launchjax_outcomes, load_case
from launchjax.cli import builtin_scenarios

pytest.importorskip("rocketpy")

ROOT = pathlib.Path(__file__).resolve().parents[1]
MARGINS = {"apogee_agl_m": 0.015, "apogee_time_s": 0.02, "max_speed_m_s": 0.06}
MEASURED = {"apogee_agl_m": 1e-3, "apogee_time_s": 1e-3, "max_speed_m_s": 1e-3}


@pytest.mark.slow
def test_launchjax_agrees_with_rocketpy():
    case = load_case()  # tools/export_rocketpy_case.py, as the benchmark loads it
    env_rp, rocket_rp, kwargs = case.build_rocketpy()
    assert (ROOT / "launchjax" / "data" / "scenarios" / "rocketpy_shared.toml").read_text() == (
        case.scenario_text(case.CASE, rocket_rp)
    ), "rocketpy_shared.toml is stale: rerun tools/export_rocketpy_case.py"
    from rocketpy import Flight

    flight = Flight(rocket=rocket_rp, environment=env_rp, **kwargs)
    elevation = case.CASE["site"]["elevation_m"]
    theirs = {
        "apogee_agl_m": flight.apogee - elevation,
        "apogee_time_s": flight.apogee_time,
        "max_speed_m_s": flight.max_speed,
        "rail_exit_speed_m_s": flight.out_of_rail_velocity,
    }

    scenario = lj.load_scenario(builtin_scenarios()["rocketpy_shared"])
    traj = scenario.simulate()
    assert traj.status_name() == "event"
    out = launchjax_outcomes(traj, scenario.env)  # as the benchmark reads them
    ours = {
        "apogee_agl_m": out["apogee_m"] - elevation,
        "apogee_time_s": out["apogee_time_s"],
        "max_speed_m_s": out["max_speed_m_s"],
        "rail_exit_speed_m_s": out["rail_exit_speed_m_s"],
    }
    for key, margin in MARGINS.items():
        error = abs(ours[key] / theirs[key] - 1)
        assert error < margin, (key, ours[key], theirs[key])
        assert error < MEASURED[key], (key, ours[key], theirs[key])
    assert ours["rail_exit_speed_m_s"] == pytest.approx(theirs["rail_exit_speed_m_s"], rel=1e-3)
