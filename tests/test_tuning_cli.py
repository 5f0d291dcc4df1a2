"""`launchjax tune` and tuned-parameter files: tune, save, fly the tuned scenario.

NESC case 06 (a sphere with drag dropped from 9.1 km): the drag coefficient is tuned so that
the altitude at 30 s is 5100 m; `launchjax run --params` then flies the tuned scenario and
its summary must show that altitude. Parameter files and [tune] tables are validated.
"""

from __future__ import annotations

import json

import jax.numpy as jnp
import numpy as np
import pytest

from launchjax import cli
from launchjax.scenario import ScenarioError
from launchjax.tuning import Track, Tuner, load_parameters, save_parameters
from launchjax.tuning_config import load_tuning

TUNE = """scenario = "nesc_06"
[tune]
steps = 40
learning_rate = 0.1
[[tune.parameter]]
path = "vehicle.aero.cd"
transform = "positive"
[[tune.term]]
type = "target"
outcome = "final_altitude_m"
target = 5100.0
scale = 10.0
"""


@pytest.mark.slow  # compiles the reverse-mode gradient and the tuned flight (~1 min)
def test_tune_writes_parameters_that_run_flies(tmp_path, capsys):
    config = tmp_path / "tune.toml"
    config.write_text(TUNE)
    out = tmp_path / "tuned"
    assert cli.main(["tune", str(config), "-o", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "parameter     vehicle.aero.cd" in text and "per gradient" in text
    values = load_parameters(out / "params.json")
    assert set(values) == {"vehicle.aero.cd"} and values["vehicle.aero.cd"] > 0.1
    assert (out / "history.csv").read_text().count("\n") == 41
    run_out = tmp_path / "run"
    argv = [
        "run",
        "nesc_06",
        "-o",
        str(run_out),
        "--no-plots",
        "--params",
        str(out / "params.json"),
    ]
    assert cli.main(argv) == 0
    summary = json.loads((run_out / "nesc_06.json").read_text())
    assert summary["final"]["altitude_m"] == pytest.approx(5100.0, abs=0.5)


@pytest.mark.parametrize(
    "change, match",
    [
        (('transform = "positive"', 'transform = "log"'), "transform = 'log'"),
        (('outcome = "final_altitude_m"', "outcome = 3"), "outcome must be a string"),
        (('path = "vehicle.aero.cd"', 'path = "vehicle.aero.cx"'), "has no field 'cx'"),
        (("steps = 40", "steps = 0"), "tune.steps = 0"),
        (("steps = 40", "steps = 40.5"), "tune.steps = 40.5 must be a whole number"),
        (("scale = 10.0", "scale = -1.0"), "scale = -1.0"),
        # Bounds bound only the bounded transform (before: read, and nothing bounded).
        (('transform = "positive"', 'transform = "positive"\nlo = 0.5\nhi = 0.2'), r"unknown key"),
        (
            ('transform = "positive"', 'transform = "bounded"\nlo = 0.05'),
            r"tune.parameter\[0\].hi is required",
        ),
        # A path term's channel is named as the term's (before: as history_channels).
        (
            (
                'type = "target"',
                'type = "path_max"\nchannel = "altitud"\nscale = 1.0\n'
                '[[tune.term]]\ntype = "target"',
            ),
            r"tune.term\[0\].channel = 'altitud' is not a channel",
        ),
    ],
)
def test_bad_tuning_files_name_the_key(tmp_path, change, match):
    config = tmp_path / "tune.toml"
    config.write_text(TUNE.replace(*change))
    with pytest.raises(ScenarioError, match=match):
        load_tuning(config)


def test_parameter_files_are_validated(tmp_path):
    path = tmp_path / "p.json"
    save_parameters(path, {"vehicle.aero.cd": 0.2}, loss=1.0)
    assert load_parameters(path) == {"vehicle.aero.cd": 0.2}
    path.write_text(json.dumps({"format": "other", "parameters": {}}))
    with pytest.raises(ValueError, match="not a launchjax parameter file"):
        load_parameters(path)
    path.write_text(json.dumps({"format": "launchjax-parameters/1", "parameters": {"a": "x"}}))
    with pytest.raises(ValueError, match="must be a finite number"):
        load_parameters(path)
    # Before: a FileNotFoundError, a JSONDecodeError and an AttributeError from inside.
    with pytest.raises(ValueError, match=r"missing\.json: cannot read the parameter file"):
        load_parameters(tmp_path / "missing.json")
    for text in ("{not json", "[1, 2]"):
        path.write_text(text)
        with pytest.raises(ValueError, match="not a launchjax parameter file"):
            load_parameters(path)


def test_a_parameter_is_a_scalar_not_a_whole_leaf():
    from launchjax.montecarlo import FlightModel
    from launchjax.scenario import load_scenario
    from launchjax.tuning import apply_parameters

    model = FlightModel.from_scenario(load_scenario(cli.builtin_scenarios()["nesc_06"]))
    # Before: 0.0 filled the whole quaternion, and the flight ran with q = 0, status ok.
    with pytest.raises(ValueError, match=r"'y0.q_ib' is a leaf of shape \(4,\)"):
        apply_parameters(model, {"y0.q_ib": 0.0})
    tuned = apply_parameters(model, {"y0.q_ib[0]": 0.5})
    assert float(tuned.y0.q_ib[0]) == 0.5


def test_builtin_falcon9_tuning_file_parses():
    import importlib.resources

    path = importlib.resources.files("launchjax") / "data" / "tuning" / "falcon9_ft_crosswind.toml"
    tuner, options = load_tuning(str(path))
    assert [p.path for p in tuner.params] == [
        "vehicle.command.guidance.kick_angle",
        "vehicle.command.guidance.kick_time",
        "vehicle.command.omega_n.values[0]",
        "vehicle.command.omega_n.values[1]",
    ]
    assert options["steps"] == 100
    assert "gimbal_delta_rad" in tuner.mc.history_channels  # added for the path term
    assert tuner.v0[0] == pytest.approx(3.0 * 3.141592653589793 / 180.0)
    assert float(tuner.mc.model.env.wind.v_ned[0]) == -25.0
    assert tuner.adjoint == "forward"  # 4 parameters


TRACK = """
[[tune.term]]
type = "track"
channel = "altitude_m"
reference = "reference.csv"
scale = 2.0
"""


def test_track_term_reads_its_reference_onto_the_output_times(tmp_path):
    # A trajectory CSV as `launchjax run` writes it, coarser than the campaign's output grid
    # (nesc_06: every 0.1 s over 30 s) and ending at 20 s: linear between, NaN after.
    t = np.arange(0.0, 20.001, 1.0)
    np.savetxt(
        tmp_path / "reference.csv",
        np.column_stack([t, 9000.0 - 10.0 * t**2, t]),
        delimiter=",",
        header="time_s,altitude_m,other",
        comments="",
    )
    config = tmp_path / "tune.toml"
    config.write_text(TUNE + TRACK)
    tuner, _ = load_tuning(config)
    track = tuner.terms[-1]
    assert isinstance(track, Track) and "altitude_m" in tuner.mc.history_channels
    ts = np.asarray(tuner.mc.ts)
    ref = np.asarray(track.reference)
    inside = ts <= 20.0
    np.testing.assert_allclose(ref[inside], np.interp(ts[inside], t, 9000.0 - 10.0 * t**2))
    assert np.all(np.isnan(ref[~inside]))
    # The term: the mean over the times with both values of ((x - ref) / scale)^2.
    x = np.where(inside, ref, 0.0) + 4.0  # 2 scales off everywhere the reference is
    hist = {"altitude_m": jnp.asarray(np.where(ts < 10.0, x, np.nan))}  # the flight ended at 10 s
    assert float(track({}, hist)) == pytest.approx(4.0, rel=1e-12)


@pytest.mark.parametrize(
    "change, match",
    [
        (("reference.csv", "missing.csv"), r"tune.term\[1\].reference: no file"),
        (('channel = "altitude_m"', 'channel = "mach"'), "no column 'mach'"),
        # Before: numpy's "could not convert string 'abc'", no key or file.
        (
            ("reference.csv", "text.csv"),
            r"tune.term\[1\].reference .*text.csv: not a table of numbers",
        ),
    ],
)
def test_bad_track_terms_name_the_key(tmp_path, change, match):
    np.savetxt(
        tmp_path / "reference.csv",
        [[0.0, 1.0], [1.0, 2.0]],
        delimiter=",",
        header="time_s,altitude_m",
        comments="",
    )
    (tmp_path / "text.csv").write_text("time_s,altitude_m\n0,1\n1,abc\n")
    config = tmp_path / "tune.toml"
    config.write_text(TUNE + TRACK.replace(*change))
    with pytest.raises(ScenarioError, match=match):
        load_tuning(config)


def test_track_reference_must_match_the_output_times():
    tuner, _ = load_tuning(cli.builtin_files("tuning")["falcon9_ft_crosswind"])
    with pytest.raises(ValueError, match="reference has 3 values"):
        Tuner(tuner.mc, tuner.params, [Track("altitude_m", (1.0, 2.0, 3.0), 1.0)])
