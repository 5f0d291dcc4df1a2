"""Tests of launchjax.propulsion: engines with nozzle back-pressure, and throttle schedules.

References are closed forms of the engine model (DESIGN.md section 4):
    T(p_a) = T_vac - p_a A_e,   T_sl = T(p0), p0 = 101 325 Pa,   Isp = T / (m_dot g0),
so any two of thrust, mass flow and Isp (sea level or vacuum) give the third, and seed 000's
Falcon 9 table (845 kN sea level, 280 kg/s, Isp 282 s) is inconsistent: 845 kN / (280 kg/s g0)
is Isp_sl = 307.7 s. The back-pressure sweep checks the thrust a stage produces inside the
vector field against n (T_vac - p(h) A_e) with p(h) the U.S. Standard Atmosphere 1976
pressure (validated against the standard's tables in test_atmosphere.py), and, at the
tropopause base, against the standard's own closed form.
"""

import itertools
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax as lj
from launchjax.constants import G0, US76_M0, US76_P0, US76_R0, US76_R_STAR
from launchjax.dynamics import evaluate
from launchjax.launch_vehicle import LaunchVehicle, Stage
from launchjax.propulsion import Engine, ThrottleSchedule

# Seed 000's Merlin 1D: thrust and mass flow kept, Isp derived (see falcon9_ft.toml).
T_SL, MDOT, AREA = 845e3, 280.0, 0.97
T_VAC = T_SL + US76_P0 * AREA  # 943 285.25 N
ISP_SL = T_SL / (MDOT * G0)  # 307.74 s
ISP_VAC = T_VAC / (MDOT * G0)  # 343.54 s

THRUSTS = {"thrust_vac": T_VAC, "thrust_sl": T_SL}
ISPS = {"isp_vac": ISP_VAC, "isp_sl": ISP_SL}


def _assert_engine(engine, rtol=1e-13):
    np.testing.assert_allclose(engine.thrust_vac, T_VAC, rtol=rtol)
    np.testing.assert_allclose(engine.mass_flow, MDOT, rtol=rtol)
    np.testing.assert_allclose(engine.exit_area, AREA, rtol=0)
    np.testing.assert_allclose(engine.thrust_sl, T_SL, rtol=rtol)
    np.testing.assert_allclose(engine.isp_vac, ISP_VAC, rtol=rtol)
    np.testing.assert_allclose(engine.isp_sl, ISP_SL, rtol=rtol)


# --- Engine.from_performance -----------------------------------------------------------------


def test_seed_000_derived_values():
    # The numbers falcon9_ft.toml quotes: 943.3 kN vacuum, Isp 307.7 s / 343.5 s.
    engine = Engine.from_performance(thrust_sl=T_SL, mass_flow=MDOT, exit_area=AREA)
    np.testing.assert_allclose(engine.thrust_vac, 943_285.25, rtol=1e-15)
    assert round(float(engine.isp_sl), 1) == 307.7
    assert round(float(engine.isp_vac), 1) == 343.5


@pytest.mark.parametrize("name", sorted(THRUSTS))
def test_thrust_and_mass_flow_give_isp(name):
    _assert_engine(Engine.from_performance(exit_area=AREA, mass_flow=MDOT, **{name: THRUSTS[name]}))


@pytest.mark.parametrize(("thrust", "isp"), list(itertools.product(sorted(THRUSTS), sorted(ISPS))))
def test_thrust_and_isp_give_mass_flow(thrust, isp):
    _assert_engine(
        Engine.from_performance(exit_area=AREA, **{thrust: THRUSTS[thrust], isp: ISPS[isp]})
    )


@pytest.mark.parametrize("name", sorted(ISPS))
def test_mass_flow_and_isp_give_thrust(name):
    _assert_engine(Engine.from_performance(exit_area=AREA, mass_flow=MDOT, **{name: ISPS[name]}))


def test_vacuum_and_sea_level_thrust_differ_by_p0_exit_area():
    for area in (0.0, 0.3, 0.97, 9.2):
        engine = Engine.from_performance(thrust_sl=T_SL, mass_flow=MDOT, exit_area=area)
        np.testing.assert_allclose(engine.thrust_vac - engine.thrust_sl, US76_P0 * area, rtol=1e-12)
        engine = Engine.from_performance(thrust_vac=T_VAC, isp_vac=ISP_VAC, exit_area=area)
        np.testing.assert_allclose(engine.thrust_sl, T_VAC - US76_P0 * area, rtol=1e-13)
    # No nozzle area: sea-level and vacuum performance coincide.
    engine = Engine.from_performance(thrust_sl=T_SL, isp_sl=ISP_SL)
    np.testing.assert_allclose(engine.thrust_vac, T_SL, rtol=1e-15)
    np.testing.assert_allclose(engine.isp_vac, ISP_SL, rtol=1e-15)


def test_seed_000_inconsistent_table_raises_with_the_numbers():
    with pytest.raises(ValueError, match="inconsistent") as info:
        Engine.from_performance(thrust_sl=845e3, mass_flow=280.0, isp_sl=282.0, exit_area=AREA)
    message = str(info.value)
    for number in ("845000", "280", "282"):
        assert re.search(rf"\b{number}\b", message), (number, message)
    assert "307.7" in message  # what the other two imply


def test_consistent_over_determined_passes():
    _assert_engine(
        Engine.from_performance(thrust_sl=T_SL, mass_flow=MDOT, isp_sl=ISP_SL, exit_area=AREA)
    )
    _assert_engine(
        Engine.from_performance(
            thrust_vac=T_VAC,
            thrust_sl=T_SL,
            mass_flow=MDOT,
            isp_vac=ISP_VAC,
            isp_sl=ISP_SL,
            exit_area=AREA,
        )
    )
    # Within the tolerance (0.05 % off, rtol 0.1 %): accepted, the first two define it.
    engine = Engine.from_performance(
        thrust_sl=T_SL, mass_flow=MDOT, isp_sl=1.0005 * ISP_SL, exit_area=AREA
    )
    _assert_engine(engine)
    with pytest.raises(ValueError, match="isp_sl"):
        Engine.from_performance(
            thrust_sl=T_SL, mass_flow=MDOT, isp_sl=1.0005 * ISP_SL, exit_area=AREA, rtol=1e-4
        )
    # A vacuum thrust that contradicts the sea-level one through p0 A_e.
    with pytest.raises(ValueError, match="thrust_sl"):
        Engine.from_performance(thrust_vac=T_VAC, thrust_sl=T_VAC, mass_flow=MDOT, exit_area=AREA)


@pytest.mark.parametrize(
    "given",
    [
        {},
        {"thrust_sl": T_SL},
        {"mass_flow": MDOT},
        {"isp_vac": ISP_VAC},
        {"thrust_sl": T_SL, "thrust_vac": T_VAC},  # thrust twice: no mass flow
    ],
)
def test_under_determined_raises(given):
    with pytest.raises(ValueError, match="two of thrust, mass flow and Isp"):
        Engine.from_performance(exit_area=AREA, **given)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"thrust_sl": -1.0, "mass_flow": MDOT},
        {"thrust_sl": T_SL, "mass_flow": 0.0},
        {"thrust_sl": T_SL, "isp_sl": np.nan},
        {"thrust_sl": T_SL, "mass_flow": MDOT, "exit_area": -0.1},
    ],
)
def test_from_performance_rejects_bad_numbers(kwargs):
    with pytest.raises(ValueError):
        Engine.from_performance(**kwargs)


def test_engine_constructor_checks():
    for bad in ((0.0, MDOT, AREA), (T_VAC, -1.0, AREA), (T_VAC, MDOT, -1.0), (np.inf, MDOT)):
        with pytest.raises(ValueError):
            Engine(*bad)


# --- Thrust at ambient pressure -------------------------------------------------------------


def test_thrust_at_sea_level_and_in_vacuum():
    engine = Engine(T_VAC, MDOT, AREA)
    np.testing.assert_allclose(engine.thrust(101325.0), T_SL, rtol=1e-15)
    np.testing.assert_allclose(engine.thrust(0.0), T_VAC, rtol=0)
    p = jnp.linspace(0.0, 2 * US76_P0, 7)
    np.testing.assert_allclose(engine.thrust(p), T_VAC - np.asarray(p) * AREA, rtol=1e-15)
    # Differentiable in the pressure and in the engine's parameters.
    np.testing.assert_allclose(jax.grad(engine.thrust)(5e4), -AREA, rtol=1e-15)
    d_area = jax.grad(lambda a: Engine(T_VAC, MDOT, a).thrust(5e4))(AREA)
    np.testing.assert_allclose(d_area, -5e4, rtol=1e-15)


def _falcon_stage_vehicle(n_engines=9):
    engine = Engine.from_performance(thrust_sl=T_SL, mass_flow=MDOT, exit_area=AREA)
    m_prop = n_engines * MDOT * 162.0
    stage = Stage(
        dry_mass=141_760.0,
        propellant_mass=m_prop,
        engine=engine,
        n_engines=n_engines,
        massprops=lj.LinearMassProperties(
            161_760.0, 570_000.0, (40.0, 0, 0), (28.0, 0, 0), (3e4, 6e6, 6e6), (1.2e5, 2.1e7, 2.1e7)
        ),
        aero=lj.NoAerodynamics(),
        gimbal_point=(1.0, 0.0, 0.0),
    )
    return LaunchVehicle([stage], 20_000.0)


def test_stage_back_pressure_thrust_along_us76_sweep():
    """The thrust in the vector field at altitude h is 9 (T_vac - p_US76(h) A_e)."""
    vehicle = _falcon_stage_vehicle()
    env = lj.Environment(omega=0.0, gravity=lj.PointMassGravity())
    heights = jnp.concatenate([jnp.linspace(0.0, 100e3, 41), jnp.array([200e3, 1000e3])])

    @jax.jit
    def thrust_and_pressure(h):
        y = lj.initial_state(
            env,
            latitude=0.3,
            longitude=-1.0,
            altitude=h,
            mass=vehicle.mass0(),
            euler_ned=(0.0, 1.2, 0.0),
            extra=vehicle.initial_extra(),
        )
        diag = evaluate(jnp.asarray(0.0), y, vehicle, env, 1)[1]
        return diag.loads.thrust_b, diag.loads.m_dot, diag.atmosphere.pressure, diag.altitude

    thrust_b, m_dot, p, h = jax.vmap(thrust_and_pressure)(heights)
    np.testing.assert_allclose(h, heights, rtol=0, atol=1e-8)  # geodetic round trip
    p_ref = np.asarray(lj.USStandardAtmosphere1976()(h).pressure)
    np.testing.assert_allclose(p, p_ref, rtol=1e-14)  # two programs: round-off
    expected = 9 * (T_VAC - p_ref * AREA)
    np.testing.assert_allclose(thrust_b[:, 0], expected, rtol=1e-14)
    np.testing.assert_array_equal(thrust_b[:, 1:], 0.0)  # gimbal at zero: along body x
    np.testing.assert_allclose(m_dot, -9 * MDOT, rtol=1e-15)  # mass flow independent of p
    # Sea level: the sea-level thrust; 1000 km: the vacuum thrust (p < 1e-8 Pa).
    np.testing.assert_allclose(thrust_b[0, 0], 9 * T_SL, rtol=1e-13)
    np.testing.assert_allclose(thrust_b[-1, 0], 9 * T_VAC, rtol=1e-14)
    assert np.all(np.diff(np.asarray(thrust_b[:, 0])) > 0)  # climbs as p falls
    # The standard's closed form at the base of the tropopause (H = 11 km geopotential):
    # p = p0 (T / T0)^(g0 M0 / (R* L)), T = 288.15 - 6.5 * 11 = 216.65 K.
    h11 = US76_R0 * 11e3 / (US76_R0 - 11e3)  # geometric altitude of H = 11 km'
    p11 = US76_P0 * (216.65 / 288.15) ** (G0 * US76_M0 / (US76_R_STAR * 6.5e-3))
    thrust11 = jax.jit(thrust_and_pressure)(jnp.asarray(h11))[0][0]
    np.testing.assert_allclose(thrust11, 9 * (T_VAC - p11 * AREA), rtol=1e-12)


def test_stage_thrust_never_negative_when_over_expanded():
    # A vacuum nozzle at sea level: T_vac - p0 A_e < 0 is clamped to zero thrust.
    stage = _falcon_stage_vehicle().stages[0]
    stage = Stage(
        dry_mass=1.0,
        propellant_mass=1.0,
        engine=Engine(50e3, 20.0, 1.0),
        n_engines=2,
        massprops=stage.massprops,
        aero=stage.aero,
    )
    thrust, m_dot = stage.thrust_magnitude(0.0, US76_P0, True)
    assert float(thrust) == 0.0
    np.testing.assert_allclose(m_dot, -40.0, rtol=0)
    thrust, m_dot = stage.thrust_magnitude(0.0, 0.0, True)
    np.testing.assert_allclose(thrust, 100e3, rtol=0)
    thrust, m_dot = stage.thrust_magnitude(0.0, 0.0, False)  # not burning
    assert float(thrust) == 0.0 and float(m_dot) == 0.0


# --- ThrottleSchedule -----------------------------------------------------------------------


def test_throttle_default_is_full_always():
    tau = ThrottleSchedule()
    np.testing.assert_array_equal(tau(jnp.array([-5.0, 0.0, 0.5, 1.0, 300.0])), 1.0)


def test_throttle_values_interpolation_and_clamping():
    times, values = (10.0, 20.0, 40.0), (1.0, 0.6, 0.8)
    tau = ThrottleSchedule(times, values)
    np.testing.assert_allclose(tau(jnp.asarray(times)), values, rtol=1e-15)
    np.testing.assert_allclose(tau(15.0), 0.8, rtol=1e-15)
    np.testing.assert_allclose(tau(25.0), 0.65, rtol=1e-14)
    np.testing.assert_allclose(tau(35.0), 0.75, rtol=1e-14)
    np.testing.assert_allclose(tau(jnp.array([-1.0, 0.0, 9.999])), 1.0, rtol=0)  # before
    np.testing.assert_allclose(tau(jnp.array([40.001, 1e4])), 0.8, rtol=0)  # after
    # Under jit and vmap, and its slope by autodiff.
    t = jnp.linspace(0.0, 50.0, 101)
    np.testing.assert_allclose(jax.jit(jax.vmap(tau))(t), np.interp(t, times, values), rtol=1e-14)
    np.testing.assert_allclose(jax.grad(tau)(12.0), -0.04, rtol=1e-12)
    np.testing.assert_allclose(jax.grad(tau)(30.0), 0.01, rtol=1e-12)
    assert float(jax.grad(tau)(45.0)) == 0.0


@pytest.mark.parametrize(
    ("times", "values", "match"),
    [
        ((0.0,), (1.0,), "length >= 2"),
        ((0.0, 1.0), (1.0,), "equal length"),
        (((0.0, 1.0),), ((1.0, 1.0),), "1-D"),
        ((0.0, 0.0), (1.0, 1.0), "strictly increasing"),
        ((5.0, 1.0), (1.0, 1.0), "strictly increasing"),
        ((0.0, np.nan), (1.0, 1.0), "finite"),
        ((0.0, 1.0), (1.0, 1.2), r"\[0, 1\]"),
        ((0.0, 1.0), (-0.1, 1.0), r"\[0, 1\]"),
    ],
)
def test_throttle_rejects_bad_input(times, values, match):
    with pytest.raises(ValueError, match=match):
        ThrottleSchedule(times, values)
