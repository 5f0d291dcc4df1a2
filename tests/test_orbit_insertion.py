"""falcon9_ft_2stage reaches a stable orbit with its built-in steering (gravity turn, then
linear-tangent steering found by tools/design_2stage_ascent.py), cut off by the
orbit-insertion event."""

import numpy as np
import pytest

from launchjax.cli import builtin_scenarios
from launchjax.constants import WGS84_A, WGS84_MU
from launchjax.events import OrbitInsertion
from launchjax.scenario import load_scenario


def _orbit(r, v, mu=WGS84_MU):
    """Two-body osculating perigee and apogee radii [m] (textbook, independent of the code)."""
    r, v = np.asarray(r), np.asarray(v)
    energy = 0.5 * v @ v - mu / np.linalg.norm(r)
    a = -mu / (2.0 * energy)
    h = np.linalg.norm(np.cross(r, v))
    e = np.sqrt(1.0 + 2.0 * energy * h**2 / mu**2)
    return a * (1 - e), a * (1 + e), a


@pytest.mark.slow
def test_two_stage_vehicle_reaches_a_stable_orbit():
    scenario = load_scenario(builtin_scenarios()["falcon9_ft_2stage"])
    traj = scenario.simulate()
    assert traj.status_name() == "event"  # ended by the cut-off, not by impact or failure
    ev = traj.events
    assert bool(ev["orbit_insertion"].occurred) and not bool(ev["ground_impact"].occurred)
    assert bool(ev["separation_1"].occurred)
    assert float(ev["separation_1"].t) == pytest.approx(165.0, abs=1e-6)  # 162 s + 3 s coast
    state = ev["orbit_insertion"].state
    r_p, r_a, a = _orbit(state.r_i, state.v_i)
    assert r_p - WGS84_A > 150e3  # perigee above 150 km: a stable orbit
    assert r_p - WGS84_A == pytest.approx(200e3, abs=5e3)  # the design target, 200 x 200 km
    assert r_a - WGS84_A == pytest.approx(200e3, abs=5e3)
    # The cut-off happens at the target orbit's energy.
    target = [e for e in scenario.events if isinstance(e, OrbitInsertion)][0]
    assert a == pytest.approx(target.semi_major_axis, rel=1e-9)
    # Propellant is left in the upper stage (the cut-off came before burnout).
    assert float(state.m) > float(scenario.vehicle.burnout_mass(1))
    assert float(state.m) < float(scenario.vehicle.stack_mass(1))
