"""Tests of launchjax.motor (RASP .eng files, the solid-motor model), launchjax.rocket (mass
properties, rail launch) and launchjax.rocket_config (scenario tables).

References are closed forms, not earlier output:
- thrust curve: I(t_b) = the trapezoid sum of the table, dI/dt = T(t), m_p(t_b) = 0 since
  m_dot = -T / c with c = I_tot / m_p0;
- mass properties: x_cg = sum m_k x_k / m and the parallel-axis sums, by hand;
- rail, on a flat non-rotating Earth with uniform gravity g and no aerodynamic force, rail at
  elevation theta: with constant thrust T and m(t) = m0 - k t (k = T / c) the CG travels
  s(t) = c (m0 / k) (u ln u - u + 1) - g sin(theta) t^2 / 2,  u = 1 - k t / m0
  (Tsiolkovsky along the rail), v(t) = -c ln u - g sin(theta) t, without rotating or leaving
  the rail line; with a thrust ramp T = T1 t / t1 the rocket is held until T = m g sin(theta),
  m = m0 - T1 t^2 / (2 t1 c): a quadratic for the lift-off time;
- gradient: d(apogee)/d(drag scale) by forward mode against central finite differences of
  the same solve.

Every flight here runs through one compiled program (`_fly`): the rockets share the built-in
`rocketpy_shared` rocket's structure (20-point motor, 18-point drag curves, 3 surfaces) and
the flat environment, only leaf values differ.
"""

import copy
import pathlib
import tomllib

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

import launchjax as lj
from benchmarks.rocketpy_compare import launchjax_outcomes
from launchjax.cli import builtin_scenarios
from launchjax.constants import DEG
from launchjax.motor import EngError, SolidMotor, read_eng
from launchjax.rocket import RailLaunchSite, Rocket, RocketAerodynamics
from launchjax.scenario import ScenarioError, parse_scenario

SCENARIO = builtin_scenarios()["rocketpy_shared"]
G = 9.80665

ENG_TEXT = """; a test motor
;   with two comment lines
T100 29 124 5-10-15 0.0377 0.0695 Test Motors Inc  ; header comment
   0.1  50.0
   0.5 100.0   ; peak
   1.0   0.0
"""


# --- .eng files ----------------------------------------------------------------------------


def test_read_eng_text_with_comments():
    eng = read_eng(ENG_TEXT)
    assert (eng.name, eng.delays, eng.manufacturer) == ("T100", "5-10-15", "Test Motors Inc")
    assert eng.diameter == pytest.approx(0.029) and eng.length == pytest.approx(0.124)
    assert (eng.propellant_mass, eng.total_mass) == (0.0377, 0.0695)
    np.testing.assert_array_equal(eng.times, [0.0, 0.1, 0.5, 1.0])  # (0, 0) put back
    np.testing.assert_array_equal(eng.thrusts, [0.0, 50.0, 100.0, 0.0])
    assert eng.comments == ("a test motor", "with two comment lines", "header comment", "peak")
    # 0.1 * 50 / 2 + 0.4 * 150 / 2 + 0.5 * 100 / 2
    assert eng.total_impulse == pytest.approx(2.5 + 30.0 + 25.0, rel=1e-15)
    assert eng.burn_time == 1.0


def test_read_eng_file_and_first_point_at_zero(tmp_path):
    path = tmp_path / "m.eng"
    path.write_text(ENG_TEXT.replace("   0.1  50.0", "   0.0  20.0\n   0.1  50.0"))
    eng = read_eng(path)
    np.testing.assert_array_equal(eng.times, [0.0, 0.1, 0.5, 1.0])
    np.testing.assert_array_equal(eng.thrusts, [20.0, 50.0, 100.0, 0.0])
    builtin = read_eng(pathlib.Path(lj.__file__).parent / "data" / "motors" / "LJ_M1650.eng")
    assert builtin.name == "LJ-M1650" and builtin.total_impulse == pytest.approx(6438.0)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("; only a comment\n", "missing header"),
        ("T100 29 124 5 0.03\n 0.1 5\n", r"line 1: header needs 7 fields"),
        ("T100 2x9 124 5 0.03 0.06 X\n 0.1 5\n", r"line 1: header field diameter_mm = '2x9'"),
        ("T100 29 124 5 0.05 0.04 X\n 0.1 5\n", "total_mass_kg = 0.04 must be >= propellant"),
        ("T100 29 124 5 0.03 0.06 X\n", "no thrust data points"),
        ("T100 29 124 5 0.03 0.06 X\n 0.2 5\n 0.2 4\n", r"line 3: time 0.2 s must be after"),
        ("T100 29 124 5 0.03 0.06 X\n 0.1 5\n 0.2 -4\n", r"line 3: thrust -4.0 N must be >= 0"),
        ("T100 29 124 5 0.03 0.06 X\n 0.1 five\n", r"line 2: thrust = 'five' is not a number"),
        ("T100 29 124 5 0.03 0.06 X\n 0.1 5 7\n", r"line 2: a data point is two numbers"),
        ("T1 29 124 5 0.03 0.06 X\n 0.1 5\nT2 29 124 5 0.03 0.06 X\n", "a second motor"),
    ],
)
def test_read_eng_errors_name_line_and_field(text, match):
    with pytest.raises(EngError, match=match):
        read_eng(text)


def test_read_eng_of_a_file_that_is_not_text_names_the_file(tmp_path):
    path = tmp_path / "binary.eng"
    path.write_bytes(b"T100 29 124 5 0.03 0.06 X\n 0.1 5\xff\n")
    with pytest.raises(EngError, match=r"binary\.eng: not a text file"):
        read_eng(path)  # before: the bare UnicodeDecodeError


# --- the motor model -----------------------------------------------------------------------


def test_solid_motor_closed_forms():
    motor = SolidMotor.from_eng(ENG_TEXT)
    m_p, impulse = 0.0377, 57.5
    assert motor.dry_mass == pytest.approx(0.0695 - 0.0377)
    np.testing.assert_array_equal(motor.jump_times(), [0.0, 0.1, 0.5, 1.0])

    @jax.jit
    def values(motor):  # one small program instead of many eager ops
        ts = jnp.array([0.05, 0.3, 0.7])
        fine = jnp.linspace(0.0, 1.0, 200001)
        flow = motor.mass_flow(fine)
        return dict(
            total=motor.total_impulse,
            c=motor.exhaust_velocity,
            t_b=motor.burnout_time,
            thrust=motor.thrust(jnp.array([-0.1, 0.05, 0.3, 0.5, 1.0, 1.5])),
            i_end=motor.impulse(1.0),
            i_mid=motor.impulse(0.3),
            di_dt=jax.vmap(jax.grad(motor.impulse))(ts),
            thrust_ts=motor.thrust(ts),
            m_end=motor.propellant_mass_at(1.0),
            flow_peak=motor.mass_flow(0.5),
            spent=-jnp.sum(0.5 * (flow[1:] + flow[:-1]) * jnp.diff(fine)),
        )

    v = values(motor)
    assert float(v["total"]) == pytest.approx(impulse, rel=1e-15)
    assert float(v["c"]) == pytest.approx(impulse / m_p, rel=1e-15)
    assert float(v["t_b"]) == 1.0
    np.testing.assert_allclose(v["thrust"], [0.0, 25.0, 75.0, 100.0, 0.0, 0.0])
    # I(t) is exact: its value at burnout, at a point inside, its derivative (the thrust).
    assert float(v["i_end"]) == pytest.approx(impulse, rel=1e-15)
    assert float(v["i_mid"]) == pytest.approx(2.5 + 0.2 * (50 + 75) / 2, rel=1e-15)
    np.testing.assert_allclose(v["di_dt"], v["thrust_ts"], rtol=1e-14)
    assert float(v["m_end"]) == pytest.approx(0.0, abs=1e-15)
    assert float(v["flow_peak"]) == pytest.approx(-100.0 * m_p / impulse, rel=1e-15)
    assert float(v["spent"]) == pytest.approx(m_p, rel=1e-8)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(times=[0.0, 0.5, 0.5], thrusts=[1.0, 2.0, 0.0]), "times must be strictly"),
        (dict(thrusts=[1.0, -2.0, 0.0]), "thrusts must be >= 0"),
        (dict(thrusts=[1.0, 2.0]), "thrusts must have equal length to times"),
        (dict(thrusts=[0.0, 0.0, 0.0]), "total impulse > 0"),
        (dict(propellant_mass=0.0), "propellant_mass must be > 0"),
        (dict(dry_mass=-1.0), "dry_mass must be >= 0"),
        (dict(dry_inertia=(0.1, -0.2, 0.2)), "dry_inertia must be >= 0"),
        (dict(propellant_inertia=(0.1, 0.2)), "propellant_inertia must have shape"),
    ],
)
def test_solid_motor_bad_input_names_the_field(kwargs, match):
    args = dict(times=[0.0, 0.5, 1.0], thrusts=[1.0, 2.0, 0.0], propellant_mass=1.0) | kwargs
    with pytest.raises(ValueError, match=match):
        SolidMotor(**args)


def _aero(**kw):
    args = dict(area=0.01, drag_mach=[0.0, 1.0], cd_power_off=[0.5, 0.6]) | kw
    return RocketAerodynamics(**args)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: _aero(area=0.0), "area must be > 0"),
        (lambda: _aero(cd_power_on=[0.4]), "cd_power_on must have equal length"),
        (lambda: _aero(x_cp=[1.0, 2.0], cn_alpha=[[2.0, 2.0]]), r"cn_alpha must have shape"),
        (lambda: _aero(drag_mach=[0.0, 0.0]), "drag_mach must be strictly increasing"),
        # Before: accepted, and the rocket flew to 8.5 x its apogee.
        (lambda: _aero(cd_power_off=[-0.5, -0.6]), r"cd_power_off must be >= 0"),
        (lambda: _aero(cd_power_on=[0.4, -0.1]), r"cd_power_on must be >= 0"),
        (lambda: Rocket("motor", 1.0, 0.0, (1, 1, 1), _aero()), "motor must be a SolidMotor"),
        (lambda: Rocket(_motor(), 0.0, 0.0, (1, 1, 1), _aero()), "dry_mass must be > 0"),
        (lambda: Rocket(_motor(), 1.0, 0.0, (1, 0, 1), _aero()), "dry_inertia must be > 0"),
        (lambda: Rocket(_motor(), 1.0, 0.0, (1, 1, 1), "aero"), "aero must be a Rocket"),
        (lambda: RailLaunchSite(0.0, 0.0, 0.0, rail_length=0.0), "rail_length must be > 0"),
        (lambda: RailLaunchSite(0.0, 0.0, 0.0, 5.0, inclination=0.0), "inclination must lie"),
        (lambda: RailLaunchSite(2.0, 0.0, 0.0, 5.0), "latitude must lie"),
    ],
)
def test_rocket_bad_input_names_the_field(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def _motor():
    return SolidMotor([0.0, 1.0], [10.0, 0.0], 1.0)


# --- mass properties -------------------------------------------------------------------------


def test_mass_properties_by_hand():
    motor = SolidMotor(
        [0.0, 2.0],
        [100.0, 0.0],
        propellant_mass=2.0,
        dry_mass=1.0,
        dry_cg=-1.0,
        dry_inertia=(0.01, 0.2, 0.2),
        propellant_cg=-0.8,
        propellant_inertia=(0.02, 0.1, 0.1),
    )
    rocket = Rocket(motor, 10.0, 0.5, (0.05, 3.0, 3.0), _aero())
    assert float(rocket.mass0()) == 13.0 and float(rocket.burnout_mass()) == 11.0
    for m, m_p in ((13.0, 2.0), (12.0, 1.0), (11.0, 0.0)):
        x = (10.0 * 0.5 + 1.0 * -1.0 + m_p * -0.8) / m
        lateral = (
            3.0 + 10.0 * (0.5 - x) ** 2 + 0.2 + 1.0 * (-1.0 - x) ** 2
            + 0.1 * m_p / 2.0 + m_p * (-0.8 - x) ** 2
        )  # fmt: skip
        np.testing.assert_allclose(rocket.cg(m), [x, 0.0, 0.0], rtol=1e-15)
        np.testing.assert_allclose(
            rocket.inertia(m), np.diag([0.06 + 0.02 * m_p / 2.0, lateral, lateral]), rtol=1e-14
        )
    dm = 1e-6
    fd = (rocket.inertia(12.0 + dm) - rocket.inertia(12.0 - dm)) / (2 * dm) * -3.0
    np.testing.assert_allclose(rocket.inertia_rate(12.0, -3.0, 2), fd, rtol=1e-7)


def test_jet_damping_and_tail_first_lift_against_rocketpy_closed_forms():
    """Jet damping M = m_dot (r_N^2/2, r_N^2/4 + l^2, r_N^2/4 + l^2) w_rel (RocketPy's
    `Flight.u_dot`: the exhaust leaves the nozzle disc at the lateral speed w l of its exit;
    before: l^2/4), and a surface's lift q S CN_alpha alpha at any alpha, tail first too
    (RocketPy's `compute_forces_and_moments`; before: ~0 within 0.006 deg of 180 deg)."""
    from launchjax.aero import air_data
    from launchjax.dynamics import FlightState, conditions

    scenario = lj.load_scenario(SCENARIO)
    rocket, env, y0 = scenario.vehicle, scenario.env, scenario.y0
    t = 1.0
    m = rocket.motor.propellant_mass_at(t) + rocket.burnout_mass()
    y = FlightState(y0.r_i, y0.v_i, y0.q_ib, y0.w_b + jnp.array([0.0, 0.5, -0.2]), m, y0.extra)
    cond = conditions(t, y, env)
    cg = rocket.cg(m)
    loads = rocket.loads(t, y, cond, cg, 2)  # free flight, burning
    lever = float(rocket.motor.nozzle_position - cg[0])
    r_n = float(rocket.motor.nozzle_radius)
    gyration = np.array([r_n**2 / 2, r_n**2 / 4 + lever**2, r_n**2 / 4 + lever**2])
    want = float(loads.m_dot) * gyration * np.asarray(cond.air.w_air_b)
    np.testing.assert_allclose(loads.moment_b - loads.aero_moment_b, want, rtol=1e-12)
    assert abs(want[1]) > 0.3  # (N m: the pitch term, 4 x the l^2 / 4 one)

    surface = RocketAerodynamics(
        0.01, [0.0, 1.0], [0.0, 0.0], lift_mach=[0.0, 1.0], cn_alpha=[[6.0, 6.0]], x_cp=[-1.0]
    )
    for lateral in (2e-2, 9e-3, 1e-3, 1e-6):
        for axial in (-100.0, 100.0):  # tail first, nose first
            v = np.array([axial, lateral, 0.0])
            air = air_data(jnp.asarray(v), 1.2, 340.0, jnp.zeros(3), jnp.zeros(3))
            force, _ = surface.loads_at(air, jnp.zeros(3), False)
            alpha = np.arctan2(lateral, axial)
            lift = 0.5 * 1.2 * (v @ v) * 0.01 * 6.0 * alpha
            # (1e-8: sin(alpha) of alpha = pi - 1e-8 holds pi's rounding, 1e-16 / 1e-8.)
            assert float(-force[1]) == pytest.approx(lift, rel=1e-7), (axial, lateral)

    # Exactly along the axis, tail first too: no lift, and a finite derivative.
    def lift_force(v):
        air = air_data(v, 1.2, 340.0, jnp.zeros(3), jnp.zeros(3))
        return surface.loads_at(air, jnp.zeros(3), False)[0]

    for axial in (-100.0, 100.0):
        v = jnp.array([axial, 0.0, 0.0])
        assert np.all(np.asarray(lift_force(v))[1:] == 0.0), axial
        assert np.all(np.isfinite(np.asarray(jax.jacrev(lift_force)(v)))), axial


# --- scenario files --------------------------------------------------------------------------


def test_builtin_scenario_loads():
    scenario = lj.load_scenario(SCENARIO)
    rocket, site = scenario.vehicle, scenario.site
    assert isinstance(rocket, Rocket) and isinstance(site, RailLaunchSite)
    assert float(scenario.y0.m) == pytest.approx(14.426 + 1.815 + 2.956)
    assert [(e.name, e.terminal) for e in scenario.events] == [("apogee", True)]
    assert float(site.inclination) == pytest.approx(85.0 * DEG)
    rail = scenario.y0.extra
    assert float(rail.exit_travel) == pytest.approx(5.2 - (0.0818 + 1.255))
    assert float(rail.gravity_along) == pytest.approx(-9.79 * np.sin(85 * DEG), rel=1e-3)
    # Body x starts along the rail.
    body_x_e = scenario.env.dcm_ei(0.0) @ lj.quaternion.dcm_from_quat(scenario.y0.q_ib)[:, 0]
    np.testing.assert_allclose(body_x_e, rail.direction_e, atol=1e-15)


def _scenario_data():
    return tomllib.loads(SCENARIO.read_text())


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (lambda d: d["vehicle"]["motor"].update(eng_file="nope.eng"), "vehicle.motor.eng_file"),
        (lambda d: d["vehicle"]["motor"].update(grains=5), r"vehicle.motor.grains = 5"),
        (lambda d: d["vehicle"].pop("dry_mass_kg"), "vehicle.dry_mass_kg is required"),
        (lambda d: d["vehicle"]["aero"].update(cd_power_on=[0.4]), "vehicle.aero.cd_power_on"),
        (
            lambda d: d["vehicle"]["aero"]["surfaces"][1].update(cn_alpha_per_rad=[1.0, 2.0]),
            r"vehicle.aero.surfaces\[1\].cn_alpha_per_rad",
        ),
        (lambda d: d["launch_site"].update(inclination_deg=95.0), "launch_site.inclination_deg"),
        (lambda d: d["launch_site"].pop("rail_length_m"), "launch_site.rail_length_m is req"),
        (lambda d: d["vehicle"]["motor"].update(dry_mass_kg=-1.0), "vehicle.motor.dry_mass_kg"),
        # A rail button farther from the nozzle than the rail is long (before: accepted, the
        # rocket "left" the rail at ignition).
        (
            lambda d: d["vehicle"].update(rail_button_m=-100.0),
            r"launch_site: rail_length = 5.2 m must exceed the rocket's rail_offset\(\)",
        ),
    ],
)
def test_scenario_errors_name_the_key(edit, match):
    data = copy.deepcopy(_scenario_data())
    edit(data)
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(data)


def test_dispersed_site_and_mass_rebuild_the_start():
    scenario = lj.load_scenario(SCENARIO)
    spec = lj.DispersionSet(
        [
            lj.Dispersion("mass", "vehicle.dry_mass", lj.Normal(0.1), mode="relative"),
            lj.Dispersion("heading", "site.heading", lj.Normal(0.1)),
        ]
    )
    model = lj.FlightModel.from_scenario(scenario)
    dispersed, draws = spec.sample(model, 0, 3)
    vehicle, env, y0, _ = dispersed.build()
    assert float(y0.m) == pytest.approx(float(vehicle.mass0()))
    assert float(vehicle.dry_mass) == pytest.approx(14.426 * (1 + float(draws["mass"])))
    direction_n = env.shape.dcm_ne(dispersed.site.latitude, dispersed.site.longitude) @ (
        y0.extra.direction_e
    )
    heading = np.arctan2(direction_n[1], direction_n[0])
    assert heading == pytest.approx(float(draws["heading"]), abs=1e-12)


# --- flights: one compiled program ---------------------------------------------------------

ENV = lj.Environment.flat(g=G, atmosphere=lj.USStandardAtmosphere1976())
SITE = RailLaunchSite(0.0, 0.0, 1400.0, rail_length=5.2, heading=0.0, inclination=80.0 * DEG)
T1 = 60.0


@eqx.filter_jit
def _fly(rocket, y0, scale):
    """Outcomes of a flight to apogee, with their derivatives w.r.t. the drag scale."""

    def outcomes(s):
        hot = eqx.tree_at(lambda r: r.aero.drag_scale, rocket, s)
        traj = lj.simulate(
            hot,
            ENV,
            y0,
            t1=T1,
            ts=jnp.array([0.0, T1]),
            events=(lj.Apogee(terminal=True),),
            tolerance=lj.Tolerance().scaled(1e-2),
            adjoint=diffrax.ForwardMode(),
        )
        ev = traj.events
        return {
            "status": traj.status,
            "liftoff_t": ev["liftoff"].t,
            "liftoff_r_i": ev["liftoff"].state.r_i,
            "exit_t": ev["rail_exit"].t,
            "exit": ev["rail_exit"].state,
            "apogee_t": ev["apogee"].t,
            "apogee_h": ENV.shape.geodetic(ev["apogee"].state.r_i)[2],
            "apogee_m": ev["apogee"].state.m,
            "apogee_occurred": ev["apogee"].occurred,
            "burnout_occurred": ev["burnout"].occurred,
            "burnout_t": ev["burnout"].t,
        }

    return jax.jvp(outcomes, (scale,), (jnp.ones_like(scale),))


def _template() -> Rocket:
    return lj.load_scenario(SCENARIO).vehicle


def _thrust_rocket(times, thrusts, propellant_mass):
    """The template rocket with another curve (20 points), no drag and no lift."""
    rocket = _template()
    new = [jnp.asarray(x, dtype=float) for x in (times, thrusts, propellant_mass)]
    return eqx.tree_at(
        lambda r: (r.motor.times, r.motor.thrusts, r.motor.propellant_mass, r.aero.cn_alpha),
        rocket,
        (*new, jnp.zeros_like(rocket.aero.cn_alpha)),
    )


def test_rail_phase_constant_thrust_closed_form():
    thrust, m_p = 1500.0, 3.0
    rocket = _thrust_rocket(np.linspace(0.0, 10.0, 20), np.full(20, thrust), m_p)
    y0 = SITE.initial_state(ENV, rocket)
    out, _ = _fly(rocket, y0, jnp.asarray(0.0))
    m0, c = float(rocket.mass0()), thrust * 10.0 / m_p
    k, g_along = thrust / c, G * np.sin(80.0 * DEG)

    def travel(t):
        u = 1.0 - k * t / m0
        return c * (m0 / k) * (u * np.log(u) - u + 1.0) - 0.5 * g_along * t**2

    def speed(t):
        return -c * np.log(1.0 - k * t / m0) - g_along * t

    length = 5.2 - float(rocket.rail_offset())
    t_exit = brentq(lambda t: travel(t) - length, 1e-6, 5.0, xtol=1e-15)
    assert float(out["liftoff_t"]) == 0.0  # released at once: T / m > g sin(theta)
    t_event = float(out["exit_t"])
    assert t_event == pytest.approx(t_exit, abs=1e-8)  # the solve's 1e-6 m of travel
    exit_state = out["exit"]
    rail = y0.extra
    r_e = exit_state.r_i  # flat, non-rotating: ECI = ECEF
    np.testing.assert_allclose(r_e, rail.origin_e + length * rail.direction_e, rtol=0, atol=1e-8)
    np.testing.assert_allclose(exit_state.v_i, speed(t_event) * rail.direction_e, atol=1e-8)
    np.testing.assert_allclose(exit_state.q_ib, y0.q_ib, rtol=0, atol=1e-13)  # no rotation
    np.testing.assert_allclose(exit_state.w_b, 0.0, atol=1e-13)
    assert float(exit_state.m) == pytest.approx(m0 - k * t_event, rel=1e-12)


def test_rail_hold_until_thrust_exceeds_weight():
    thrust, ramp, m_p = 1000.0, 0.2, 3.0
    times = np.concatenate([[0.0], np.linspace(ramp, 10.0, 19)])
    thrusts = np.concatenate([[0.0], np.full(19, thrust)])
    rocket = _thrust_rocket(times, thrusts, m_p)
    y0 = SITE.initial_state(ENV, rocket)
    out, _ = _fly(rocket, y0, jnp.asarray(0.0))
    m0, g_along = float(rocket.mass0()), G * np.sin(80.0 * DEG)
    c = float(rocket.motor.exhaust_velocity)
    # thrust t / ramp = g_along (m0 - thrust t^2 / (2 ramp c)): a t^2 + b t - m0 g_along = 0
    a, b = g_along * thrust / (2 * ramp * c), thrust / ramp
    t_liftoff = (-b + np.sqrt(b**2 + 4 * a * m0 * g_along)) / (2 * a)
    assert float(out["liftoff_t"]) == pytest.approx(t_liftoff, abs=1e-9)
    np.testing.assert_array_equal(out["liftoff_r_i"], y0.r_i)  # held in place until then
    assert float(out["exit_t"]) > t_liftoff


def test_a_motor_that_burns_out_on_the_rail_coasts_from_the_rail_exit():
    # 1000 N s in 0.05 s: the rocket leaves the 5 m rail at ~50 m/s after its motor is out.
    # Before, the burn phase began after its end time and never ended: no burnout, and the
    # power-on drag curve for the whole flight.
    rocket = _thrust_rocket(np.linspace(0.0, 0.05, 20), np.full(20, 20000.0), 3.0)
    y0 = SITE.initial_state(ENV, rocket)
    out, _ = _fly(rocket, y0, jnp.asarray(1.0))
    t_b = float(rocket.motor.burnout_time)
    assert t_b == pytest.approx(0.05) and float(out["exit_t"]) > t_b
    assert bool(out["burnout_occurred"]) and float(out["burnout_t"]) == float(out["exit_t"])
    assert bool(out["apogee_occurred"])


def test_apogee_gradient_wrt_drag_scale():
    rocket = _template()
    y0 = SITE.initial_state(ENV, rocket)
    out, tangent = _fly(rocket, y0, jnp.asarray(1.0))
    assert int(out["status"]) == lj.FlightStatus.event and bool(out["apogee_occurred"])
    # The propellant is spent at burnout: the mass at apogee is the burnout mass.
    assert float(out["apogee_m"]) == pytest.approx(float(rocket.burnout_mass()), rel=1e-8)
    h = 1e-3
    plus, _ = _fly(rocket, y0, jnp.asarray(1.0 + h))
    minus, _ = _fly(rocket, y0, jnp.asarray(1.0 - h))
    for key in ("apogee_h", "apogee_t"):  # (event times are located to 1e-8 s: not exit_t)
        fd = (float(plus[key]) - float(minus[key])) / (2 * h)
        assert float(tangent[key]) == pytest.approx(fd, rel=1e-4), key
    assert float(tangent["apogee_h"]) < -100.0  # more drag, lower apogee


def test_thrust_curve_knots_are_declared_and_keep_a_loose_tolerance_accurate():
    """The rocket's jump times are its thrust curve's knots, so steps end on them instead of
    the error control stepping across each kink. The shared case with RocketPy (20 knots)
    at its tolerance (1000 x the defaults): apogee and its time within 1 cm and 0.1 ms of
    a 1e-5 x tighter Dopri8 flight. Before (undeclared): 13 cm and 0.47 ms at these
    tolerances."""
    scenario = lj.load_scenario(builtin_scenarios()["rocketpy_shared"])
    rocket = scenario.vehicle
    np.testing.assert_array_equal(rocket.jump_times(), rocket.motor.times)

    def apogee(**options):
        out = launchjax_outcomes(scenario.simulate(**options), scenario.env)
        return out["apogee_m"], out["apogee_time_s"]

    h, t = apogee()
    h_ref, t_ref = apogee(solver="dopri8", tolerance=scenario.tolerance.scaled(1e-5))
    assert abs(h - h_ref) < 0.01 and abs(t - t_ref) < 1e-4, (h - h_ref, t - t_ref)
