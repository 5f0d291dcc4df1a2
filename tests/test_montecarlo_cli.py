"""Monte Carlo campaign files and `launchjax montecarlo`: parsing, errors, one real campaign.

The built-in falcon9_ft campaign is parsed and checked without flying (the notebook test
flies it); the CLI test flies a small campaign over NESC case 06 and checks the files, the
statistics, the plots and that a re-run with --resume has nothing left to do.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pandas as pd
import pytest

from launchjax import cli
from launchjax.dispersions import Occurrence, TruncatedNormal
from launchjax.montecarlo import SampleStatus
from launchjax.montecarlo_config import builtin_campaigns, load_campaign
from launchjax.scenario import ScenarioError
from launchjax.simulate import Tolerance
from launchjax.wind import DirectionalWindProfile

DEG = np.pi / 180.0


def test_builtin_campaign_parses_with_its_dispersions():
    assert "falcon9_ft" in builtin_campaigns()
    mc = load_campaign("falcon9_ft")
    names = [d.name for d in mc.dispersions.dispersions]
    for expected in (
        "thrust_1",
        "mass_flow_1",
        "isp_1",
        "dry_mass_1",
        "propellant_mass_1",
        "ca_scale",
        "cn_scale",
        "x_cp_shift",
        "cg_offset_y",
        "inertia_scale",
        "thrust_misalignment",
        "wind_scale",
        "wind_direction",
        "launch_azimuth",
        "attitude_error",
        "engine_out",
    ):
        assert expected in names
    (corr,) = mc.dispersions.correlations
    assert corr.names == ("thrust_1", "mass_flow_1") and corr.matrix[0][1] == 0.9
    by_name = {d.name: d for d in mc.dispersions.dispersions}
    assert isinstance(by_name["propellant_mass_1"].distribution, TruncatedNormal)
    assert isinstance(by_name["engine_out"].distribution, Occurrence)
    # Degrees in the file, radians in the model.
    assert by_name["launch_azimuth"].distribution.sigma == pytest.approx(0.1 * DEG)
    # The campaign's wind replaces the scenario's still air; nominal scale 0.
    assert isinstance(mc.model.env.wind, DirectionalWindProfile)
    assert float(mc.model.env.wind.scale) == 0.0
    assert mc.limits.max_alpha == pytest.approx(15 * DEG)
    # Its steps are bounded by stability: PI step control at loose tolerances (the file).
    assert mc.step_control == "pi" and mc.tolerance == Tolerance().scaled(3e4)
    # 400 kPa deg is 6981 Pa rad: the summaries' unit (max_qbar_alpha_pa_rad), shown in
    # kPa deg by the report (before, the limit was 400e3 / DEG, 3283 x too large: never hit).
    assert mc.limits.max_qbar_alpha == pytest.approx(400e3 * np.pi / 180)
    assert mc.limits.max_qbar_alpha * 1e-3 * 180 / np.pi == pytest.approx(400.0)
    assert mc.max_steps == 8000 and mc.history_samples == 100 and mc.batching == "map"
    assert mc.ts[1] - mc.ts[0] == 1.0 and mc.t1 == 200.0


def _campaign(tmp_path, extra: str) -> str:
    path = tmp_path / "c.toml"
    path.write_text('scenario = "nesc_06"\n' + extra)
    return str(path)


@pytest.mark.parametrize(
    "extra, match",
    [
        (
            '[[dispersion]]\nname = "a"\npath = "vehicle.aero.cdd"\ndistribution = "normal"\n'
            "sigma = 0.1\n",
            "has no field 'cdd'",
        ),
        (
            '[[dispersion]]\nname = "a"\npath = "vehicle.aero.cd"\ndistribution = "normal"\n'
            "sigma = -0.1\n",
            "sigma = -0.1 must be >= 0",
        ),
        (
            '[[dispersion]]\nname = "a"\npath = "vehicle.aero.cd"\ndistribution = "gauss"\n'
            "sigma = 0.1\n",
            r"dispersion\[0\].distribution = 'gauss' must be one of",
        ),
        (
            '[[dispersion]]\nname = "a"\npath = "vehicle.aero.cd"\ndistribution = "normal"\n'
            "sigma = 0.1\nsigmaa = 2\n",
            r"unknown key\(s\) dispersion\[0\].sigmaa",
        ),
        ("[montecarlo]\nmax_steps = 0\n", "montecarlo.max_steps = 0 must be >= 1"),
        # Before: an OverflowError from diffrax's loop, and numpy asking for 224 GiB.
        ("[montecarlo]\nmax_steps = 1e300\n", "montecarlo.max_steps = 1e.300 must be >= 1 and <= "),
        ("[montecarlo]\noutput_step_s = 1e-9\n", "montecarlo.output_step_s = 1e-09 gives"),
        ("[montecarlo]\nseed = 2.5\n", "montecarlo.seed = 2.5 must be a whole number"),
        (
            '[montecarlo]\nbatching = "pmap"\n',
            r"montecarlo.batching = 'pmap' must be one of \['map', 'vmap'\]",
        ),
        (
            '[montecarlo]\nstep_control = "PI"\n',
            r"montecarlo.step_control = 'PI' must be one of \['integral', 'pi'\]",
        ),
        ('[montecarlo]\nhistory_channels = ["altitude_km"]\n', "altitude_km"),
        (
            '[[dispersion]]\nname = "a"\npath = "vehicle.aero.cd"\ndistribution = "normal"\n'
            'sigma = 0.1\n[[dispersion]]\nname = "b"\npath = "vehicle.mass"\n'
            'distribution = "normal"\nsigma = 0.1\n[[correlation]]\nnames = ["a", "b"]\n'
            "matrix = [[1.0, 1.5], [1.5, 1.0]]\n",
            "must lie in",
        ),
    ],
)
def test_bad_campaign_files_name_the_entry(tmp_path, extra, match):
    with pytest.raises(ScenarioError, match=match):
        load_campaign(_campaign(tmp_path, extra))


def test_an_angle_unit_converts_every_distribution_in_absolute_and_replace_modes(tmp_path):
    entry = '[[dispersion]]\nname = "{n}"\npath = "vehicle.aero.cd"\nunit = "deg"\n{body}\n'
    bodies = {
        "normal": 'distribution = "normal"\nsigma = 2.0\nmean = 1.0',
        "truncated": 'distribution = "truncated_normal"\nsigma = 2.0\nlo = -3.0\nhi = 4.0',
        "uniform": 'distribution = "uniform"\nlo = -3.0\nhi = 4.0',
        # A lognormal median is the leaf's own value (here an angle put in its place); its
        # sigma is of log(x), without a unit. (It was read without the degree: 57 x.)
        "lognormal": 'distribution = "lognormal"\nsigma = 0.1\nmedian = 90.0\nmode = "replace"',
        "occurrence": 'distribution = "occurrence"\nprobability = 0.5\nlo = 1.0\nhi = 2.0',
    }
    text = "".join(entry.format(n=n, body=b) for n, b in bodies.items())
    d = {
        x.name: x.distribution
        for x in load_campaign(_campaign(tmp_path, text)).dispersions.dispersions
    }
    assert (d["normal"].sigma, d["normal"].mean) == pytest.approx((2 * DEG, DEG))
    assert (d["truncated"].lo, d["truncated"].hi) == pytest.approx((-3 * DEG, 4 * DEG))
    assert (d["uniform"].lo, d["uniform"].hi) == pytest.approx((-3 * DEG, 4 * DEG))
    assert (d["lognormal"].median, d["lognormal"].sigma) == pytest.approx((90 * DEG, 0.1))
    assert (d["occurrence"].lo, d["occurrence"].hi) == pytest.approx((DEG, 2 * DEG))


@pytest.mark.parametrize("mode", ["relative", "factor"])
def test_an_angle_unit_on_a_draw_without_a_unit_is_refused(tmp_path, mode):
    text = (
        '[[dispersion]]\nname = "a"\npath = "vehicle.aero.cd"\ndistribution = "normal"\n'
        f'sigma = 0.1\nmean = 1.0\nunit = "deg"\nmode = "{mode}"\n'
    )
    with pytest.raises(ScenarioError, match="unit = 'deg' is for mode 'absolute' or 'replace'"):
        load_campaign(_campaign(tmp_path, text))


def test_the_campaign_file_chooses_the_batching(tmp_path):
    path = _campaign(tmp_path, '[montecarlo]\nbatching = "vmap"\n')
    assert load_campaign(path).batching == "vmap"


def test_a_scenario_file_with_dispersion_tables_is_a_campaign(tmp_path):
    scenario = cli.builtin_scenarios()["nesc_06"].read_text()
    path = tmp_path / "dispersed_nesc_06.toml"
    path.write_text(
        scenario
        + '\n[montecarlo]\nseed = 7\n[[dispersion]]\nname = "cd"\npath = "vehicle.aero.cd"\n'
        'distribution = "uniform"\nlo = -0.01\nhi = 0.01\n'
    )
    mc = load_campaign(str(path))
    assert mc.seed == 7 and [d.name for d in mc.dispersions.dispersions] == ["cd"]
    assert mc.model.site is None  # a rigid body with an initial state


def test_unknown_campaign_is_a_clear_error(capsys):
    assert cli.main(["montecarlo", "no_such_campaign", "-n", "2"]) == 2
    assert "built-in campaigns: falcon9_ft" in capsys.readouterr().err


def test_bad_worker_count_is_a_clear_error(tmp_path, capsys):
    argv = ["montecarlo", "falcon9_ft", "-n", "2", "--workers", "0", "-o", str(tmp_path / "o")]
    assert cli.main(argv) == 2
    assert "workers must be a positive integer, got 0" in capsys.readouterr().err


@pytest.mark.slow  # compiles a batched flight (~20 s); the Falcon 9 campaign runs in the notebook
def test_cli_flies_a_campaign_and_resumes(tmp_path, capsys, monkeypatch):
    config = _campaign(
        tmp_path,
        '[montecarlo]\nhistory_channels = ["altitude_m"]\nhistory_samples = 2\n'
        '[[dispersion]]\nname = "cd"\npath = "vehicle.aero.cd"\ndistribution = "normal"\n'
        'sigma = 0.05\nmode = "relative"\n',
    )
    out = tmp_path / "mc"
    argv = ["montecarlo", config, "-n", "6", "--chunk", "3", "-o", str(out), "--quiet"]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert "samples       6" in text and "max_qbar_pa" in text
    table = pd.read_parquet(out / "samples")
    assert sorted(table["index"]) == list(range(6)) and (table["status"] == 0).all()
    # NESC 06 falls for 30 s: more drag, higher at the end.
    r = np.corrcoef(table["disp.cd"], table["final_altitude_m"])[0, 1]
    assert r > 0.99
    stats = json.loads((out / "statistics.json").read_text())
    assert stats["n"] == 6 and stats["samples_needed_for_0.99865_at_90"] == 1705
    manifest = json.loads((out / "manifest.json").read_text())
    assert sorted(manifest["chunks"]) == ["0", "1"]
    assert tomllib.loads(next(iter(manifest["config"]["config"]["sources"].values())))
    assert (out / "histories" / "chunk-000000.nc").exists()
    assert any(p.suffix == ".png" for p in (out / "plots").iterdir())
    # Everything is done: a resumed run computes nothing and compiles nothing, the campaign
    # file named by another path too (before: "the configuration differs").
    assert cli.main(argv + ["--resume", "--no-plots"]) == 0
    assert "nothing left to compute" in capsys.readouterr().out
    monkeypatch.chdir(tmp_path)
    assert cli.main(["montecarlo", "c.toml", *argv[2:], "--resume", "--no-plots"]) == 0
    assert "nothing left to compute" in capsys.readouterr().out
    # The same directory without --resume is refused.
    assert cli.main(argv + ["--no-plots"]) == 2


@pytest.mark.slow  # compiles two batched NESC 06 flights (~10 s)
def test_the_qbar_alpha_limit_in_kpa_deg_flags_the_samples_above_it(tmp_path):
    # The file's limit is in kPa deg, the summaries' q-bar alpha in Pa rad: samples whose
    # peak (shown in kPa deg by the report) lies above the limit fail, the others pass.
    dispersions = (
        '[[dispersion]]\nname = "v_east"\npath = "y0.v_i[1]"\ndistribution = "uniform"\n'
        "lo = -60.0\nhi = 60.0\n"
    )
    free = load_campaign(_campaign(tmp_path, dispersions)).run_indices(np.arange(6))
    peaks = np.degrees(free["max_qbar_alpha_pa_rad"]) / 1e3  # kPa deg
    assert (free["status"] == 0).all()
    low, high = np.sort(peaks)[2:4]  # (the falling sphere: ~2300 kPa deg, ~1 % apart)
    assert high - low > 1e-3 * high
    limit = float(0.5 * (low + high))  # three samples above it, three below
    path = tmp_path / "limited.toml"
    path.write_text(
        f'scenario = "nesc_06"\n[montecarlo]\nmax_qbar_alpha_kpa_deg = {limit!r}\n' + dispersions
    )
    limited = load_campaign(str(path)).run_indices(np.arange(6))
    expected = np.where(peaks > limit, SampleStatus.excessive_qbar_alpha, SampleStatus.ok)
    np.testing.assert_array_equal(limited["status"], expected)
