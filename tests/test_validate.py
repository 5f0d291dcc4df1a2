"""Acceptance against the NASA NESC 6-DOF check cases (NASA/TM-2015-218675).

Reference data: launchjax/data/nesc/ (provenance in tools/import_nesc.py). Criterion, from
the issue: every channel the reference sims share lies inside the envelope of the sims,
widened by no more than the family's own spread, at every 0.1 s (`launchjax.validate`).
"""

import dataclasses
import tomllib

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from launchjax import cli, validate
from launchjax.constants import FT

CASE_IDS = list(validate.CASES)
BUILTIN_DIR = cli.builtin_scenarios()["nesc_01"].parent


@pytest.fixture(scope="module")
def flights():
    """One flight per case, shared by the tests of this module."""
    return {case: validate.fly(validate.load_case(case)) for case in CASE_IDS}


# --- the comparison machinery (no flights) --------------------------------------------------


def test_envelope_is_widened_by_the_spread_and_no_more():
    refs = np.array([[1.0, 2.0], [1.5, 2.0], [2.0, 2.0]])  # spread 1 at t0, 0 at t1
    for ours, excess_ok in ((np.array([2.99, 2.0]), True), (np.array([3.01, 2.0]), False)):
        stats = validate.compare_to_family(ours, refs, angle=False)
        assert np.all(stats["excess"] <= 1.0) == excess_ok
    stats = validate.compare_to_family(np.array([0.02, 2.0]), refs, angle=False)
    assert stats["excess"][0] == pytest.approx(0.98) and stats["excess"][1] == 0.0
    np.testing.assert_allclose(stats["median"], [1.5, 2.0])
    np.testing.assert_allclose(stats["spread"], [1.0, 0.0])


def test_angles_compare_across_the_branch_cut():
    deg = np.pi / 180
    refs = np.array([[179.9], [-179.95], [179.8]]) * deg
    stats = validate.compare_to_family(np.array([-179.99 * deg]), refs, angle=True)
    assert abs(stats["dev"][0]) < 0.2 * deg
    assert stats["spread"][0] == pytest.approx(0.25 * deg)
    assert stats["excess"][0] == 0.0


def test_reference_data_on_the_grid_in_their_units():
    refs = validate.reference_data("01")
    assert sorted(refs) == ["01", "02", "03", "04", "05", "06"]
    for sim, cols in refs.items():
        assert np.all(np.isfinite(cols["altitudeMsl_ft"])), sim  # SIM 05's float32 times too
        assert cols["altitudeMsl_ft"][0] == pytest.approx(30000.0)
        np.testing.assert_allclose(cols["time"], np.arange(301) * 0.1, atol=1e-6)
    assert "eulerAngle_deg_Roll" not in refs["03"]  # SIM 03 carries no attitude


def test_unknown_case_is_refused():
    with pytest.raises(ValueError, match="04"):
        validate.validate_case("04")
    assert validate.main(output="unused", cases=["04"], plots=False) == 2


# --- the five cases -------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("case", CASE_IDS)
def test_case_inside_the_widened_envelope_at_every_step(flights, case):
    traj, _ = flights[case]
    assert traj.status_name() == "ok"
    rows = validate.validate_case(case, flight=flights[case])
    compared = {r["channel"] for r in rows}
    # every channel at least two sims carry is compared (SIM 03 has no attitude or mach)
    assert compared == {c.name for c in validate.CHANNELS}
    bad = [r for r in rows if not r["inside"]]
    assert not bad, "\n" + validate.format_table(bad)


@pytest.mark.slow
def test_wrong_earth_constants_are_caught(flights):
    """The criterion has teeth: the TM's 1.407644311e16 ft^3/s^2 converted with the exact
    foot, 3.986004801e14 m^3/s^2, instead of the 3.986004418e14 the reference sims fly
    (+9.6e-8), moves case 01's v_D(30 s) by 2.8e-5 m/s: outside."""
    scenario = validate.load_case("01")
    env = eqx.tree_at(
        lambda e: e.gravity.mu, scenario.env, jnp.asarray(3.986004801e14, dtype=float)
    )
    wrong = validate.fly(dataclasses.replace(scenario, env=env))
    rows = {r["channel"]: r for r in validate.validate_case("01", flight=wrong)}
    assert not rows["v_d_m_s"]["inside"]
    assert rows["v_d_m_s"]["max_abs_dev"] == pytest.approx(3.1e-6 * FT * 30.0, rel=0.05)


@pytest.mark.slow
def test_validate_command_case_06(tmp_path, flights):
    out = tmp_path / "val"
    assert cli.main(["validate", "--cases", "06", "--no-plots", "-o", str(out)]) == 0
    for name in ("validation.csv", "validation.json", "validation.md"):
        assert (out / name).exists(), name
    assert "| 06 |" in (out / "validation.md").read_text()
    assert not list(out.glob("*.png"))


@pytest.mark.slow
def test_validate_writes_plots(tmp_path, flights):
    pytest.importorskip("matplotlib")
    assert validate.main(output=tmp_path, cases=["9"], plots=True) == 0
    assert (tmp_path / "nesc_09.png").stat().st_size > 10_000


# NASA's reference SIM 06 at t = 30 s for the cases whose data are not shipped (NESC_data/
# Atmospheric_checkcases/Atmos_XX_*/Atmos_XX_sim_06.csv in nasa/simupy-flight, commit
# 85e50874dd7ec7e7cae889b308cffddd92b79683): altitude [ft], v_N, v_E, v_D [ft/s], latitude,
# longitude [deg]. Tolerances: the family spreads at 30 s of the analogous shipped cases
# (README: case 06, 0.9 ft and 0.14 ft/s; case 09, 4.3 ft and 0.16 ft/s).
SIM06_AT_30S = {
    "04": ((16231.3167, 0.0, 0.0, 867.10366, 0.0, 0.0), (0.9, 0.14)),
    "05": ((16276.3952, 0.0, 1.84389, 864.47892, 0.0, 5.346992e-5), (0.9, 0.14)),
    "07": ((16285.1719, 0.0, 4.70841, 863.96572, 0.0, 1.2854278e-4), (0.9, 0.14)),
    "08": ((16291.0088, 0.0, 8.73135, 863.69297, 0.0, 2.7358728e-4), (0.9, 0.14)),
    "10": ((10114.3930, 611.52545, -1.06373, 184.45963, 0.0621347, -7.847412e-5), (4.3, 0.16)),
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(SIM06_AT_30S))
def test_reconstructed_cases_match_nasa_reference(case):
    (h, vn, ve, vd, lat, lon), (tol_h, tol_v) = SIM06_AT_30S[case]
    traj, ch = validate.fly(validate.load_case(case))
    assert traj.status_name() == "ok"
    deg = 180.0 / np.pi
    assert ch["altitude_m"][-1] / FT == pytest.approx(h, abs=tol_h)
    for name, want in (("v_n_m_s", vn), ("v_e_m_s", ve), ("v_d_m_s", vd)):
        assert ch[name][-1] / FT == pytest.approx(want, abs=tol_v), name
    # ground track: 1e-6 deg is 0.1 m on the ground
    assert ch["latitude_rad"][-1] * deg == pytest.approx(lat, abs=1e-5)
    assert ch["longitude_rad"][-1] * deg == pytest.approx(lon, abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("case", [f"{i:02d}" for i in range(1, 11)])
def test_every_builtin_nesc_scenario_flies_its_whole_time(case):
    """Each built-in `nesc_XX` scenario (last in this file: the flights above compiled its
    program in this process) flies to its final time, every channel finite."""
    scenario = validate.load_case(case)
    traj, ch = validate.fly(scenario)
    assert traj.status_name() == "ok", traj.status_name()
    assert bool(np.all(np.asarray(traj.valid)))
    assert float(traj.t_final) == pytest.approx(scenario.t1)
    for key, value in ch.items():
        assert np.all(np.isfinite(value)), key
    data = tomllib.loads((BUILTIN_DIR / f"nesc_{case}.toml").read_text())
    assert ch["altitude_m"][0] == pytest.approx(data["initial"]["altitude_m"], abs=1e-6)
