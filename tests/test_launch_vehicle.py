"""Tests of launchjax.launch_vehicle (stages, pad hold, staging), launch_site and
vehicle_config, through whole flights of `simulate`.

References are closed forms, not earlier output:
- Tsiolkovsky: in vacuum without gravity, a stage burning from m0 to m_b at any throttle
  gains the speed Isp_vac g0 ln(m0 / m_b) along its thrust line;
- total impulse: in vacuum the thrust is n tau T_vac and the mass flow n tau m_dot, so
  the integral of the thrust over a stage's burn is Isp_vac g0 m_prop, whatever tau(t) is;
- burn times: the stage burns out when n m_dot int(tau dt) = m_prop (t_b = m_prop / (n m_dot)
  at full throttle; after an engine-out at t_e, t_b = t_e + (m_prop - n m_dot t_e) /
  ((n - 1) m_dot));
- staging: mass m0 - n m_dot t within a burn, constant in a coast, dropping by exactly the
  stage's dry mass at separation with the velocity unchanged; CG and inertia follow each
  stack's linear law in mass;
- pad hold: held to the rotating Earth (r_e constant, v_e = 0) until T = m g_up, g_up the
  point-mass gravity along the local geodetic up at the pad: lift-off at
  t = (m0 - T / g_up) / (n m_dot);
- gradients: central finite differences of the same solve.

The small vehicles and environments share one PyTree structure (`_vehicle`, `_environment`:
the leaves differ), so `_run` compiles once for most tests.
"""

import copy
import dataclasses
import os
import pathlib
import tomllib

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax as lj
from launchjax.constants import G0, US76_P0, WGS84_A, WGS84_E2, WGS84_MU, WGS84_OMEGA
from launchjax.launch_site import LaunchSite
from launchjax.launch_vehicle import LaunchVehicle, Stage
from launchjax.propulsion import Engine, ThrottleSchedule
from launchjax.scenario import ScenarioError, load_scenario, parse_scenario
from launchjax.tvc import ConstantGimbal, ZeroGimbal

SCENARIOS = pathlib.Path(lj.__file__).parent / "data" / "scenarios"

# --- A small two-stage vehicle -----------------------------------------------------------------

PAYLOAD = 50.0
DRY = (200.0, 30.0)
PROP = (600.0, 120.0)
N_ENGINES = (3, 1)
MDOT = (10.0, 6.0)  # per engine [kg/s]: burns of 20 s each
ISP = (280.0, 320.0)  # vacuum [s]
EXIT_AREA = (0.02, 0.03)
COAST = 2.0
M_FULL = (PAYLOAD + DRY[1] + PROP[1] + DRY[0] + PROP[0], PAYLOAD + DRY[1] + PROP[1])  # 1000, 200
M_BURNOUT = (M_FULL[0] - PROP[0], M_FULL[1] - PROP[1])  # 400, 80
CG_FULL, CG_EMPTY = (3.0, 6.5), (4.0, 7.0)  # body x of each stack's CG [m]
J_FULL = (np.array([200.0, 4000.0, 4100.0]), np.array([30.0, 400.0, 410.0]))
J_EMPTY = (np.array([100.0, 2500.0, 2600.0]), np.array([15.0, 250.0, 260.0]))
GIMBAL_X = (0.0, 5.0)
T_BURN = tuple(PROP[k] / (N_ENGINES[k] * MDOT[k]) for k in range(2))  # 20 s, 20 s

T1 = 60.0
TS = jnp.linspace(0.0, T1, 121)
TOL = lj.Tolerance().scaled(1e-4)


def _vehicle(
    *,
    thrust=None,
    mass_flow=MDOT[0],
    coast=COAST,
    delta=0.0,
    kappa=0.0,
    cd=0.0,
    engine_out_time=np.inf,
    throttle=ThrottleSchedule(),
):
    """The two-stage vehicle; `thrust` [N] and `mass_flow` [kg/s] per first-stage engine
    (default thrust: Isp_vac g0 m_dot)."""
    stages = []
    for k in range(2):
        mdot = mass_flow if k == 0 else MDOT[k]
        t_vac = ISP[k] * G0 * mdot if (k == 1 or thrust is None) else thrust
        stages.append(
            Stage(
                dry_mass=DRY[k],
                propellant_mass=PROP[k],
                engine=Engine(t_vac, mdot, EXIT_AREA[k]),
                n_engines=N_ENGINES[k],
                massprops=lj.LinearMassProperties(
                    M_BURNOUT[k],
                    M_FULL[k],
                    (CG_EMPTY[k], 0.0, 0.0),
                    (CG_FULL[k], 0.0, 0.0),
                    J_EMPTY[k],
                    J_FULL[k],
                ),
                aero=lj.ConstantDrag(cd, 0.5),
                gimbal_point=(GIMBAL_X[k], 0.0, 0.0),
                throttle=throttle if k == 0 else ThrottleSchedule(),
                engine_out_time=engine_out_time if k == 0 else np.inf,
                coast_time=coast if k == 0 else 0.0,
            )
        )
    return LaunchVehicle(stages, PAYLOAD, ConstantGimbal(delta, kappa))


def _environment(*, omega=0.0, mu=0.0, rho0=0.0):
    """WGS 84 Earth rotating at omega, point-mass gravity mu (0: none), exponential atmosphere
    of sea-level density rho0 (0: vacuum, p = rho R T = 0). Zero mu and rho0 are set as
    leaves (the constructors ask for > 0) so that every environment has one structure."""
    env = lj.Environment(
        omega=jnp.asarray(omega, dtype=float),  # an array: traced, not static, under jit
        gravity=lj.PointMassGravity(),
        atmosphere=lj.ExponentialAtmosphere(),
    )
    return eqx.tree_at(
        lambda e: (e.gravity.mu, e.atmosphere.rho0),
        env,
        (jnp.asarray(mu, dtype=float), jnp.asarray(rho0, dtype=float)),
    )


def _pad(env, vehicle, latitude=0.0):
    """Vertical on the pad, at rest on the Earth (launch azimuth east)."""
    site = LaunchSite(latitude=latitude, longitude=0.0, altitude=0.0, azimuth=np.pi / 2)
    return site.initial_state(env, vehicle)


@eqx.filter_jit
def _run(vehicle, env, y0, ts, t1=T1):
    return lj.simulate(vehicle, env, y0, t1=t1, ts=ts, events=(), tolerance=TOL)


@eqx.filter_jit
def _diagnostics(traj):
    return traj.diagnostics()


def _fly(vehicle, env, latitude=0.0, ts=TS):
    traj = _run(vehicle, env, _pad(env, vehicle, latitude), ts)
    assert traj.status_name() == "ok"
    return traj


@pytest.fixture(scope="module")
def vacuum_flight():
    """Nominal flight in vacuum without gravity (lift-off at t0: weight is zero)."""
    vehicle = _vehicle()
    env = _environment()
    traj = _fly(vehicle, env)
    return vehicle, env, traj, _diagnostics(traj)


def _speed_gain(traj, start, end):
    v0 = traj.events[start].state.v_i if start else _pad(traj.env, traj.vehicle).v_i
    return float(jnp.linalg.norm(traj.events[end].state.v_i - v0))


# --- Structure (no flight) ---------------------------------------------------------------------


def test_phases_masses_and_jump_times():
    vehicle = _vehicle(engine_out_time=8.0, throttle=ThrottleSchedule((5.0, 10.0), (1.0, 0.6)))
    assert vehicle.n_phases == 5
    assert vehicle.phase_event_names() == (
        "liftoff",
        "burnout_1",
        "separation_1",
        "burnout_2",
    )  # the last stage is never separated: it coasts to the end
    np.testing.assert_allclose(vehicle.mass0(), 1000.0, rtol=0)
    np.testing.assert_allclose([vehicle.burnout_mass(k) for k in range(2)], M_BURNOUT, rtol=0)
    np.testing.assert_allclose([s.burn_time() for s in vehicle.stages], (20.0, 20.0), rtol=1e-15)
    # Throttle knots, the end ones included (the slope changes there too), and engine-out.
    jumps = set(np.asarray(vehicle.jump_times()).tolist())
    assert {5.0, 10.0, 8.0} <= jumps


def test_constructors_reject_bad_input():
    stage = _vehicle().stages[0]
    kwargs = dict(
        dry_mass=1.0,
        propellant_mass=1.0,
        engine=stage.engine,
        n_engines=1,
        massprops=stage.massprops,
        aero=stage.aero,
    )
    for bad in (
        {"n_engines": 2.0},
        {"n_engines": 0},
        {"dry_mass": -1.0},
        {"propellant_mass": 0.0},
        {"gimbal_point": (0.0, 0.0)},
        {"coast_time": -1.0},
        {"misalignment": (0.0, 2.0)},  # radians beyond 90 deg (degrees given?): before, flown
    ):
        with pytest.raises(ValueError):
            Stage(**(kwargs | bad))
    with pytest.raises(ValueError, match="non-empty"):
        LaunchVehicle([], 10.0)
    with pytest.raises(ValueError, match="payload_mass"):
        LaunchVehicle([stage], -1.0)
    with pytest.raises(ValueError, match="AbstractGimbalCommand"):
        LaunchVehicle([stage], 10.0, command=lambda t, y, d: 0.0)


# --- Rocket equation, impulse, staging -----------------------------------------------------------


def test_tsiolkovsky_per_stage_in_vacuum_without_gravity(vacuum_flight):
    _, _, traj, _ = vacuum_flight
    dv = [ISP[k] * G0 * np.log(M_FULL[k] / M_BURNOUT[k]) for k in range(2)]
    np.testing.assert_allclose(_speed_gain(traj, None, "burnout_1"), dv[0], rtol=1e-9)
    np.testing.assert_allclose(_speed_gain(traj, "separation_1", "burnout_2"), dv[1], rtol=1e-9)
    # Coasts keep the velocity; the whole flight gains the sum, along the thrust line (x).
    v = np.asarray(traj.y_final.v_i)
    np.testing.assert_allclose(v[0], sum(dv), rtol=1e-9)
    assert np.all(np.abs(v[1:]) < 1e-9 * v[0])
    assert float(traj.events["liftoff"].t) == 0.0


def test_total_impulse_equals_isp_g0_propellant_under_throttle():
    # Stage 1 throttles from 1 down to 0.6 over 10 s: int(tau) = 8 s, so 240 kg are burnt by
    # t = 10 s and the other 360 kg at 18 kg/s: burnout at 30 s, separation 32 s, then 20 s.
    throttle = ThrottleSchedule((0.0, 10.0), (1.0, 0.6))
    vehicle = _vehicle(throttle=throttle)
    traj = _fly(vehicle, _environment())
    diag = _diagnostics(traj)
    t_b1, t_s1, t_b2 = (float(traj.events[e].t) for e in ("burnout_1", "separation_1", "burnout_2"))
    np.testing.assert_allclose([t_b1, t_s1, t_b2], [30.0, 32.0, 52.0], rtol=0, atol=1e-9)
    ts, phases = np.asarray(traj.ts), np.asarray(traj.phases)
    thrust = np.linalg.norm(np.asarray(diag.loads.thrust_b), axis=-1)
    t_vac = [s.engine.thrust_vac for s in vehicle.stages]
    tau = np.interp(ts, (0.0, 10.0), (1.0, 0.6))
    burning = phases == 1
    np.testing.assert_allclose(thrust[burning], 3 * t_vac[0] * tau[burning], rtol=1e-14)
    # Trapezoids over each burn (thrust piecewise linear, kinks on the grid), plus the
    # constant-thrust pieces between the grid and the burn's start and end.
    for k, (phase, start, end) in enumerate(((1, 0.0, t_b1), (3, t_s1, t_b2))):
        t, f = ts[phases == phase], thrust[phases == phase]
        impulse = np.trapezoid(f, t) + f[0] * (t[0] - start) + f[-1] * (end - t[-1])
        np.testing.assert_allclose(impulse, ISP[k] * G0 * PROP[k], rtol=1e-9)
    # The rocket equation does not care about the throttle.
    dv1 = ISP[0] * G0 * np.log(M_FULL[0] / M_BURNOUT[0])
    np.testing.assert_allclose(_speed_gain(traj, None, "burnout_1"), dv1, rtol=1e-9)


def test_fixed_step_flies_a_vehicle_with_jump_times():
    # A fixed step does not land on the throttle knots (declared jump times): it flies across
    # them, and the staging events, the burn times and the rocket equation come out as with
    # adaptive steps (before, diffrax refused: its jump-time clipping is for adaptive steps).
    vehicle = _vehicle(throttle=ThrottleSchedule((0.0, 10.0), (1.0, 0.6)))
    env = _environment()
    traj = lj.simulate(vehicle, env, _pad(env, vehicle), t1=T1, ts=TS, events=(), dt=0.25)
    assert traj.status_name() == "ok"
    assert int(traj.num_steps) == pytest.approx(T1 / 0.25, abs=len(vehicle.phase_event_names()))
    events = [float(traj.events[e].t) for e in ("burnout_1", "separation_1", "burnout_2")]
    np.testing.assert_allclose(events, [30.0, 32.0, 52.0], rtol=0, atol=1e-7)
    dv = [ISP[k] * G0 * np.log(M_FULL[k] / M_BURNOUT[k]) for k in range(2)]
    np.testing.assert_allclose(_speed_gain(traj, None, "burnout_1"), dv[0], rtol=1e-8)
    np.testing.assert_allclose(_speed_gain(traj, "separation_1", "burnout_2"), dv[1], rtol=1e-8)
    with pytest.raises(ValueError, match="jump_ts needs adaptive stepping"):
        lj.simulate(vehicle, env, _pad(env, vehicle), t1=T1, dt=0.25, jump_ts=[5.0])


def test_mass_cg_and_inertia_through_staging(vacuum_flight):
    vehicle, _, traj, diag = vacuum_flight
    ev = traj.events
    times = {name: float(ev[name].t) for name in ("liftoff", "burnout_1", "separation_1")}
    np.testing.assert_allclose(list(times.values()), [0.0, 20.0, 22.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(ev["burnout_2"].t, 42.0, rtol=0, atol=1e-9)
    assert "separation_2" not in ev  # the last stage coasts to the end
    # Masses: dry mass dropped exactly at separation, velocity unchanged (momentum).
    np.testing.assert_allclose(ev["burnout_1"].state.m, M_BURNOUT[0], rtol=1e-14)
    np.testing.assert_allclose(ev["separation_1"].state.m, M_FULL[1], rtol=1e-14)
    np.testing.assert_allclose(
        ev["burnout_1"].state.m - ev["separation_1"].state.m, DRY[0], rtol=1e-12
    )
    np.testing.assert_allclose(ev["burnout_2"].state.m, M_BURNOUT[1], rtol=1e-14)
    np.testing.assert_allclose(
        ev["separation_1"].state.v_i, ev["burnout_1"].state.v_i, rtol=1e-14, atol=1e-12
    )
    # Phases, mass, CG and inertia at the saved times (away from the event times).
    ts = np.asarray(traj.ts)
    away = np.min(np.abs(ts[:, None] - np.array([20.0, 22.0, 42.0])), axis=1) > 1e-6
    expected_phase = np.select([ts < 20, ts < 22, ts < 42], [1, 2, 3], 4)
    np.testing.assert_array_equal(np.asarray(traj.phases)[away], expected_phase[away])
    m = np.select(
        [ts <= 20, ts <= 22, ts <= 42],
        [M_FULL[0] - 30.0 * ts, M_BURNOUT[0], M_FULL[1] - 6.0 * (ts - 22.0)],
        M_BURNOUT[1],
    )
    np.testing.assert_allclose(traj.ys.m, m, rtol=1e-12)
    stage = np.where(np.asarray(traj.phases) <= 2, 0, 1)  # the stack each sample was in
    s = (m - np.take(M_BURNOUT, stage)) / np.take(PROP, stage)  # propellant fraction
    cg = np.take(CG_EMPTY, stage) + s * (np.take(CG_FULL, stage) - np.take(CG_EMPTY, stage))
    j_empty, j_full = np.stack(J_EMPTY)[stage], np.stack(J_FULL)[stage]
    inertia = j_empty + s[:, None] * (j_full - j_empty)
    cg_b, inertia_b = np.asarray(diag.cg_b), np.asarray(diag.inertia_b)
    np.testing.assert_allclose(cg_b[:, 0], cg, rtol=1e-12)
    np.testing.assert_array_equal(cg_b[:, 1:], 0.0)
    np.testing.assert_allclose(np.diagonal(inertia_b, axis1=1, axis2=2), inertia, rtol=1e-12)
    # Continuous within a stage (a step between samples no larger than the linear law's
    # slope times the mass burnt), one jump at separation: stage 1 empty -> stage 2 full.
    dm = np.abs(np.diff(m))
    step = np.abs(np.diff(cg_b[:, 0]))
    same_stage = stage[1:] == stage[:-1]
    slope = (np.abs(np.take(CG_FULL, stage) - np.take(CG_EMPTY, stage)) / np.take(PROP, stage))[1:]
    assert np.all(step[same_stage] <= slope[same_stage] * dm[same_stage] * (1 + 1e-9) + 1e-12)
    assert np.count_nonzero(~same_stage) == 1
    # At separation: from stage 1's empty stack to stage 2's full one.
    m_before, m_after = ev["burnout_1"].state.m, ev["separation_1"].state.m
    np.testing.assert_allclose(vehicle.cg(m_before, 2)[0], CG_EMPTY[0], rtol=1e-14)
    np.testing.assert_allclose(vehicle.cg(m_after, 3)[0], CG_FULL[1], rtol=1e-14)
    np.testing.assert_allclose(np.diag(vehicle.inertia(m_before, 2)), J_EMPTY[0], rtol=1e-12)
    np.testing.assert_allclose(np.diag(vehicle.inertia(m_after, 3)), J_FULL[1], rtol=1e-12)


def test_engine_out_reduces_thrust_and_delays_burnout(vacuum_flight):
    _, _, nominal, nominal_diag = vacuum_flight
    t_out = 8.0
    vehicle = _vehicle(engine_out_time=t_out)
    traj = _fly(vehicle, _environment())
    diag = _diagnostics(traj)
    # Burnout when 3 m_dot t_out + 2 m_dot (t_b - t_out) = m_prop: t_b = 26 s, not 20 s.
    t_b = t_out + (PROP[0] - 3 * MDOT[0] * t_out) / (2 * MDOT[0])
    np.testing.assert_allclose(traj.events["burnout_1"].t, t_b, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        traj.events["burnout_1"].t - nominal.events["burnout_1"].t, 6.0, rtol=0, atol=1e-9
    )
    np.testing.assert_allclose(traj.events["separation_1"].t, t_b + COAST, rtol=0, atol=1e-9)
    np.testing.assert_allclose(traj.events["burnout_2"].t, t_b + COAST + 20.0, rtol=0, atol=1e-9)
    ts = np.asarray(traj.ts)
    thrust = np.linalg.norm(np.asarray(diag.loads.thrust_b), axis=-1)
    thrust_nominal = np.linalg.norm(np.asarray(nominal_diag.loads.thrust_b), axis=-1)
    before, after = ts < t_out, (ts >= t_out) & (ts < t_b - 1e-6)
    np.testing.assert_allclose(thrust[before], thrust_nominal[before], rtol=1e-15)
    np.testing.assert_allclose(thrust[after], 2.0 / 3.0 * 3 * vehicle.stages[0].engine.thrust_vac)
    np.testing.assert_allclose(
        traj.ys.m[after], 1000.0 - 240.0 - 20.0 * (ts[after] - 8), rtol=1e-12
    )
    # Same Isp: the same speed at burnout.
    np.testing.assert_allclose(
        _speed_gain(traj, None, "burnout_1"), _speed_gain(nominal, None, "burnout_1"), rtol=1e-9
    )


# --- Pad hold -------------------------------------------------------------------------------------

LATITUDE = 28.5 * np.pi / 180


def _pad_geometry(latitude, altitude=0.0):
    """ECEF position [m], geodetic up and g_up = -g . up of point-mass gravity on the pad."""
    n = WGS84_A / np.sqrt(1 - WGS84_E2 * np.sin(latitude) ** 2)
    r = np.array(
        [(n + altitude) * np.cos(latitude), 0.0, (n * (1 - WGS84_E2) + altitude) * np.sin(latitude)]
    )
    up = np.array([np.cos(latitude), 0.0, np.sin(latitude)])
    return r, up, WGS84_MU * (r @ up) / np.linalg.norm(r) ** 3


def _pad_channels(traj):
    diag = _diagnostics(traj)
    c_eb = jnp.einsum("nij,njk->nik", diag.dcm_ei, diag.dcm_ib)
    return np.asarray(diag.r_e), np.asarray(diag.v_e), np.asarray(c_eb[:, :, 0]), diag


def test_pad_hold_below_unit_thrust_to_weight():
    # 3 kN < 400 kg g: not even the burnt-out stage lifts off. It burns out on the pad
    # (20 s) and stays there, at its burnout mass, moving with the Earth.
    env = _environment(omega=WGS84_OMEGA, mu=WGS84_MU)
    vehicle = _vehicle(thrust=1000.0)
    r_pad, up, g_up = _pad_geometry(LATITUDE)
    assert 3 * 1000.0 < M_BURNOUT[0] * g_up
    traj = _fly(vehicle, env, LATITUDE)
    assert not bool(traj.events["liftoff"].occurred)
    np.testing.assert_array_equal(traj.phases, 0)
    r_e, v_e, nose_e, _ = _pad_channels(traj)
    np.testing.assert_allclose(r_e, np.broadcast_to(r_pad, r_e.shape), rtol=0, atol=1e-6)
    np.testing.assert_allclose(v_e, 0.0, rtol=0, atol=1e-8)
    np.testing.assert_allclose(nose_e, np.broadcast_to(up, nose_e.shape), rtol=0, atol=1e-12)
    ts = np.asarray(traj.ts)
    m = np.where(ts < 20.0, M_FULL[0] - 30.0 * ts, M_BURNOUT[0])
    np.testing.assert_allclose(traj.ys.m, m, rtol=1e-10)


def test_pad_hold_lifts_off_when_thrust_reaches_weight():
    # T/W = 0.9 at ignition; the pad lets go when thrust reaches m times the upward specific
    # force that holds the vehicle on the rotating Earth, g_up - omega^2 (r_perp . up)
    # (weight less the centrifugal relief): once 100 kg are burnt, at 10/3 s.
    env = _environment(omega=WGS84_OMEGA, mu=WGS84_MU)
    r_pad, up, g_up = _pad_geometry(LATITUDE)
    g_up = g_up - WGS84_OMEGA**2 * (r_pad[0] * up[0] + r_pad[1] * up[1])
    thrust = 0.9 * M_FULL[0] * g_up / 3
    vehicle = _vehicle(thrust=thrust)
    t_liftoff = (M_FULL[0] - 3 * thrust / g_up) / (3 * MDOT[0])
    traj = _fly(vehicle, env, LATITUDE)
    liftoff = traj.events["liftoff"]
    assert bool(liftoff.occurred)
    np.testing.assert_allclose(liftoff.t, t_liftoff, rtol=0, atol=1e-9)
    np.testing.assert_allclose(liftoff.state.m, 3 * thrust / g_up, rtol=1e-12)
    r_e, v_e, _, diag = _pad_channels(traj)
    ts = np.asarray(traj.ts)
    held = ts < t_liftoff
    np.testing.assert_array_equal(np.asarray(traj.phases)[held], 0)
    np.testing.assert_allclose(v_e[held], 0.0, rtol=0, atol=1e-8)
    # Then it climbs: Earth-relative speed up and height grow from zero.
    flying = (ts > t_liftoff) & (ts < 20.0)
    np.testing.assert_array_equal(np.asarray(traj.phases)[flying], 1)
    climb = v_e[flying] @ up
    assert np.all(climb > 0) and np.all(np.diff(climb) > 0)
    assert np.all(np.diff(np.asarray(diag.altitude)[flying]) > 0)
    # Just after lift-off the climb rate is ~ (T/m - g_up) dt, tiny: T/W passes through 1.
    assert climb[0] < 0.1


def test_pad_hold_lifts_off_against_the_back_pressure_of_a_high_pad():
    # A pad 2 km up in an atmosphere: each engine gives T_vac - p_pad A_e, and the pad lets go
    # when that reaches m (g_up - omega^2 r_perp . up) there. The pad's environment is taken
    # once, at the start of the flight (`LaunchVehicle.flight_constants`): the vehicle does not
    # move relative to the Earth while it is held, and this checks that its lift-off time is
    # the one of the environment at the pad.
    altitude = 2000.0
    env = _environment(omega=WGS84_OMEGA, mu=WGS84_MU, rho0=1.225)
    r_pad, up, g_up = _pad_geometry(LATITUDE, altitude)
    g_up = g_up - WGS84_OMEGA**2 * (r_pad[0] * up[0] + r_pad[1] * up[1])
    p_pad = float(env.atmosphere(altitude).pressure)
    back = p_pad * EXIT_AREA[0]
    assert back > 1000.0  # a third of the thrust: a condition without it lifts off at t0
    t_sl = 0.9 * M_FULL[0] * g_up / 3  # per engine, at the pad's pressure
    vehicle = _vehicle(thrust=t_sl + back)
    site = LaunchSite(latitude=LATITUDE, longitude=0.0, altitude=altitude, azimuth=np.pi / 2)
    traj = _run(vehicle, env, site.initial_state(env, vehicle), TS)
    assert traj.status_name() == "ok"
    t_liftoff = (M_FULL[0] - 3 * t_sl / g_up) / (3 * MDOT[0])
    liftoff = traj.events["liftoff"]
    assert bool(liftoff.occurred)
    np.testing.assert_allclose(liftoff.t, t_liftoff, rtol=0, atol=1e-9)
    np.testing.assert_allclose(liftoff.state.m, 3 * t_sl / g_up, rtol=1e-12)
    r_e, v_e, _, diag = _pad_channels(traj)
    held = np.asarray(traj.ts) < t_liftoff
    np.testing.assert_array_equal(np.asarray(traj.phases)[held], 0)
    np.testing.assert_allclose(r_e[held], np.broadcast_to(r_pad, r_e[held].shape), atol=1e-6)
    np.testing.assert_allclose(np.asarray(diag.atmosphere.pressure)[held], p_pad, rtol=1e-12)


# --- Falcon 9 FT of seed 000 ----------------------------------------------------------------------


@pytest.mark.slow
def test_falcon9_vertical_rise_on_non_rotating_earth():
    """The default falcon9_ft (gimbal at zero, vertical) on a non-rotating Earth climbs straight.

    Its airframe is aerodynamically unstable (x_cp 51-56 m above the base, ahead of the CG at
    28-40 m), so any asymmetry grows, e-fold in ~1.5 s near max q: the quaternion's 1e-16
    round-off from cos(pi/2) tumbles it by ~70 s, and the scenario's zonal gravity has, through
    J3, a 3.7e-5 m/s^2 north-south component on the Equator that tumbles it by ~40 s. Here the
    attitude is the exact vertical and gravity J2 (symmetric about the Equator), so the flight
    stays exactly on the local vertical and the burn runs its full 162 s.
    """
    scenario = load_scenario(SCENARIOS / "falcon9_ft.toml")
    vehicle = eqx.tree_at(lambda v: v.command, scenario.vehicle, ZeroGimbal())  # gimbal held at 0
    scenario = dataclasses.replace(scenario, vehicle=vehicle)
    env = eqx.tree_at(lambda e: (e.omega, e.gravity), scenario.env, (0.0, lj.J2Gravity()))
    site = LaunchSite(0.0, 0.0, 0.0, np.pi / 2, 60.0)
    y0 = site.initial_state(env, scenario.vehicle)
    exact = jnp.array([np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0])  # body x = up, z = east
    np.testing.assert_allclose(y0.q_ib, exact, rtol=0, atol=1e-15)
    y0 = eqx.tree_at(lambda y: y.q_ib, y0, exact)
    # T/W at lift-off 9 x 845 kN / (570 t x g), g = mu/a^2 (1 + 1.5 J2) on the Equator.
    g = WGS84_MU / WGS84_A**2 * (1 + 1.5 * lj.J2Gravity().j2)
    assert round(9 * 845e3 / (570_000.0 * float(g)), 2) == 1.36
    scenario = dataclasses.replace(scenario, env=env)
    traj = scenario.simulate(y0, t1=170.0, ts=np.linspace(0.0, 170.0, 35))
    assert traj.status_name() == "ok"
    ev = traj.events
    assert bool(ev["liftoff"].occurred) and float(ev["liftoff"].t) == 0.0
    assert bool(ev["tower_clear"].occurred) and not bool(ev["ground_impact"].occurred)
    np.testing.assert_allclose(ev["burnout_1"].t, 162.0, rtol=0, atol=1e-6)
    np.testing.assert_allclose(ev["burnout_1"].state.m, 570_000.0 - 9 * 280.0 * 162.0, rtol=1e-12)
    r = np.asarray(traj.ys.r_i)  # = ECEF: the Earth does not turn
    np.testing.assert_array_less(np.abs(r[:, 1:]), 1e-6)  # horizontal drift
    altitude = np.linalg.norm(r, axis=-1) - WGS84_A
    assert np.all(np.diff(altitude) > 0) and altitude[-1] > 100e3


# --- Gradients and batches ------------------------------------------------------------------------

R_EQUATOR = WGS84_A


def _grad_setup():
    """A flight through the atmosphere on the rotating Earth with a small constant gimbal."""
    env = _environment(omega=WGS84_OMEGA, mu=WGS84_MU, rho0=1.225)
    vehicle = _vehicle(cd=0.3, delta=2e-5, kappa=0.5)
    return vehicle, env, _pad(env, vehicle)


def _perturbed(vehicle, mass_flow, delta):
    return eqx.tree_at(
        lambda v: (v.stages[0].engine.mass_flow, v.command.delta), vehicle, (mass_flow, delta)
    )


def _outcome(traj):
    """Lateral position (first order in the gimbal) plus height (mass flow) at t1 [m]."""
    r = traj.y_final.r_i
    return r[1] + r[2] + 1e-2 * (jnp.linalg.norm(r) - R_EQUATOR)


# XLA's CPU backend at LLVM optimisation level 0 (the suite's setting, `conftest.py`) computes
# this gradient 1e-4 off (relative, the gimbal angle's) for some forms of the phase-end
# condition, right at levels 1 to 3 (jaxlib 0.10.2, 2026-12-18; see
# `test_xla_default_optimisation.py`, which runs this test under XLA's default). The flights
# agree to round-off at every level.
LLVM_O0 = "xla_backend_optimization_level=0" in os.environ.get("XLA_FLAGS", "")


@pytest.mark.slow
@pytest.mark.skipif(LLVM_O0, reason="runs under XLA's default: test_xla_default_optimisation.py")
def test_grad_through_staging_matches_finite_differences():
    vehicle, env, y0 = _grad_setup()
    p0 = np.array([MDOT[0], 2e-5])

    @jax.jit
    @jax.grad
    def grad(p):
        traj = lj.simulate(
            _perturbed(vehicle, p[0], p[1]), env, y0, t1=T1, ts=TS, events=(), tolerance=TOL
        )
        return _outcome(traj)

    g = np.asarray(grad(jnp.asarray(p0)))
    assert np.all(np.isfinite(g)) and np.all(g != 0)

    def outcome(p):  # the same solve, forward only (`_run` is compiled already)
        traj = _run(_perturbed(vehicle, p[0], p[1]), env, y0, TS)
        assert traj.status_name() == "ok"
        return float(_outcome(traj)), float(traj.events["burnout_1"].t)

    errors = {0: [], 1: []}
    for rel in (1e-3, 1e-4, 1e-5):
        for i in range(2):
            h = rel * p0[i]
            up, down = outcome(p0 + h * np.eye(2)[i]), outcome(p0 - h * np.eye(2)[i])
            fd = (up[0] - down[0]) / (2 * h)
            errors[i].append(abs(fd / g[i] - 1))
            if i == 0 and rel == 1e-4:
                # The mass flow moves burnout: d t_b / d m_dot = -m_prop / (n m_dot^2).
                dtb = (up[1] - down[1]) / (2 * h)
                np.testing.assert_allclose(dtb, -PROP[0] / (3 * MDOT[0] ** 2), rtol=1e-6)
    assert min(errors[0]) < 1e-5, errors
    assert min(errors[1]) < 1e-5, errors


@pytest.mark.slow
def test_vmap_over_dispersed_thrust_and_drag_equals_loop():
    env = _environment(omega=WGS84_OMEGA, mu=WGS84_MU, rho0=1.225)
    nominal = _vehicle(cd=0.3)
    y0 = _pad(env, nominal)

    def disperse(thrust_scale, drag_scale):
        return eqx.tree_at(
            lambda v: (
                [v.stages[k].engine.thrust_vac for k in range(2)]
                + [v.stages[k].aero.cd for k in range(2)]
            ),
            nominal,
            [thrust_scale * nominal.stages[k].engine.thrust_vac for k in range(2)]
            + [drag_scale * nominal.stages[k].aero.cd for k in range(2)],
        )

    thrust_scales = jnp.array([0.97, 1.0, 1.03, 1.01])
    drag_scales = jnp.array([1.2, 0.8, 1.0, 0.9])
    batch = eqx.filter_jit(eqx.filter_vmap(_run, in_axes=(0, None, None, None)))(
        jax.vmap(disperse)(thrust_scales, drag_scales), env, y0, TS
    )
    finals = []
    for i, (a, b) in enumerate(zip(thrust_scales, drag_scales)):
        one = _run(disperse(a, b), env, y0, TS)
        assert int(batch.status[i]) == int(one.status) == 0
        # A sample at an event time may come from either side of it (pre- or post-jump state,
        # by round-off in the event time): compare the others.
        t_events = np.array([float(r.t) for r in one.events.values()])
        away = np.min(np.abs(np.asarray(TS)[:, None] - t_events), axis=1) > 1e-6
        np.testing.assert_allclose(batch.ys.r_i[i][away], one.ys.r_i[away], rtol=1e-13, atol=1e-6)
        np.testing.assert_allclose(batch.ys.v_i[i][away], one.ys.v_i[away], rtol=1e-11, atol=1e-9)
        np.testing.assert_allclose(batch.ys.m[i][away], one.ys.m[away], rtol=1e-13)
        np.testing.assert_allclose(batch.y_final.r_i[i], one.y_final.r_i, rtol=1e-13, atol=1e-6)
        for name, record in one.events.items():
            np.testing.assert_allclose(batch.events[name].t[i], record.t, rtol=0, atol=1e-9)
        finals.append(float(jnp.linalg.norm(one.y_final.v_i)))
    # The dispersions matter: more thrust or less drag, more speed.
    assert len(set(np.round(finals, 3))) == len(finals)


# --- Vehicle files -----------------------------------------------------------------------------


def _falcon9_data():
    return tomllib.loads((SCENARIOS / "falcon9_ft.toml").read_text())


def test_load_falcon9_scenarios():
    scenario = load_scenario(SCENARIOS / "falcon9_ft.toml")
    vehicle = scenario.vehicle
    (stage,) = vehicle.stages
    assert stage.n_engines == 9
    np.testing.assert_allclose(stage.engine.thrust_vac, 845e3 + US76_P0 * 0.97, rtol=1e-15)
    np.testing.assert_allclose(stage.engine.mass_flow, 280.0, rtol=0)
    np.testing.assert_allclose(stage.burn_time(), 162.0, rtol=1e-15)
    np.testing.assert_allclose(vehicle.mass0(), 570_000.0, rtol=0)
    np.testing.assert_allclose(vehicle.burnout_mass(0), 161_760.0, rtol=0)
    np.testing.assert_allclose(stage.gimbal_point, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(stage.actuator.delta_max, 5.0 * np.pi / 180, rtol=1e-15)
    assert scenario.events[0].name == "tower_clear"
    np.testing.assert_allclose(scenario.y0.m, 570_000.0, rtol=0)

    two = load_scenario(SCENARIOS / "falcon9_ft_2stage.toml").vehicle
    assert [s.n_engines for s in two.stages] == [9, 1]
    np.testing.assert_allclose(two.mass0(), 554_940.0, rtol=0)
    # Second stage: 981 kN at Isp 348 s in vacuum: 287.5 kg/s, 374 s for 107.5 t.
    np.testing.assert_allclose(two.stages[1].engine.mass_flow, 981e3 / (348.0 * G0), rtol=1e-15)
    assert round(float(two.stages[1].burn_time())) == 374
    np.testing.assert_allclose(two.stages[0].coast_time, 3.0, rtol=0)
    np.testing.assert_allclose(two.stack_mass(1), 13_000.0 + 4_000.0 + 107_500.0, rtol=0)
    assert round(9 * 845e3 / (554_940.0 * G0), 2) == 1.40


def _stage(data):
    return data["vehicle"]["stages"][0]


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        # Seed 000's table: 845 kN, 280 kg/s and 282 s do not agree.
        (
            lambda d: _stage(d)["engine"].__setitem__("isp_sl_s", 282.0),
            r"vehicle\.stages\[0\]\.engine: inconsistent.*845000.*280.*282",
        ),
        (lambda d: _stage(d).__setitem__("dry_mass_kg", -1.0), r"stages\[0\]\.dry_mass_kg"),
        (lambda d: _stage(d).__setitem__("dry_mass", 1.0), r"unknown key.*stages\[0\]\.dry_mass "),
        (lambda d: _stage(d)["engine"].__setitem__("isp", 300.0), r"unknown key.*engine\.isp "),
        (lambda d: _stage(d).__setitem__("n_engines", 9.5), r"stages\[0\]\.n_engines.*integer"),
        (lambda d: _stage(d).__setitem__("n_engines", 9.0), r"stages\[0\]\.n_engines.*integer"),
        (lambda d: _stage(d).__setitem__("n_engines", "9"), r"stages\[0\]\.n_engines"),
        (lambda d: _stage(d).__setitem__("n_engines", 0), r"stages\[0\]\.n_engines"),
        (lambda d: _stage(d).__setitem__("engine", {"thrust_sl_n": 1e5}), r"engine: .*two of"),
        (
            lambda d: _stage(d)["mass"].__setitem__("inertia_full_kg_m2", [-1.0, 2e7, 2e7]),
            r"stages\[0\]\.mass: inertia_full",
        ),
        (
            lambda d: _stage(d)["mass"].__setitem__("inertia_empty_kg_m2", "big"),
            r"stages\[0\]\.mass\.inertia_empty_kg_m2",
        ),
        (
            lambda d: _stage(d).__setitem__("throttle", {"times_s": [0, 9], "values": [1, 2]}),
            r"stages\[0\]\.throttle",
        ),
        (
            lambda d: d["vehicle"].__setitem__(
                "gimbal_command",
                {"type": "schedule", "times_s": [0, 0], "pitch_deg": [0, 1], "yaw_deg": [0, 0]},
            ),
            r"vehicle\.gimbal_command",
        ),
        (lambda d: d["vehicle"].__setitem__("stages", []), r"vehicle\.stages"),
        (
            lambda d: d["launch_site"].__setitem__("latitude_deg", 91.0),
            r"launch_site\.latitude_deg",
        ),
        # A model's own checks name the table (before: the bare message, no key path).
        (
            lambda d: _stage(d)["aero"].__setitem__(
                "mach", [*_stage(d)["aero"]["mach"][:-2], 6, 4]
            ),
            r"vehicle\.stages\[0\]\.aero: mach must be strictly increasing",
        ),
        (
            lambda d: d["vehicle"]["control"].__setitem__(
                "guidance", {"type": "pitch_program", "times_s": [10, 0], "elevation_deg": [90, 80]}
            ),
            r"vehicle\.control\.guidance: times must be strictly increasing",
        ),
        (
            lambda d: d["vehicle"]["control"].__setitem__(
                "guidance",
                {"type": "pitch_program", "times_s": [0, 10], "elevation_deg": [90, 500]},
            ),
            r"guidance\.elevation_deg = \[90\.0, 500\.0\] must be within \[-90, 90\]",
        ),
        (  # before: accepted, the thrust line turned 60 deg off the axis
            lambda d: _stage(d).__setitem__("misalignment_deg", [0.0, 60.0]),
            r"stages\[0\]\.misalignment_deg = \[0\.0, 60\.0\] must be within \[-45, 45\] deg",
        ),
        (  # before: 1 was taken as true
            lambda d: d["vehicle"]["control"]["guidance"].__setitem__("in_plane", 1),
            r"guidance\.in_plane = 1 must be one of",
        ),
    ],
)
def test_vehicle_file_errors_name_the_key(edit, match):
    data = _falcon9_data()
    edit(data)
    with pytest.raises(ScenarioError, match=match):
        parse_scenario(data)


def test_vehicle_file_gimbal_commands_and_misalignment():
    data = _falcon9_data()
    del data["vehicle"]["control"]  # open loop instead of the attitude controller
    data["vehicle"]["gimbal_command"] = {"type": "constant", "delta_deg": 2.0, "kappa_deg": 30.0}
    _stage(data)["misalignment_deg"] = [0.1, -0.2]
    _stage(data)["engine_out_time_s"] = 50.0
    vehicle = parse_scenario(copy.deepcopy(data)).vehicle
    np.testing.assert_allclose(vehicle.command.delta, 2.0 * np.pi / 180, rtol=1e-15)
    np.testing.assert_allclose(vehicle.command.kappa, 30.0 * np.pi / 180, rtol=1e-15)
    np.testing.assert_allclose(vehicle.stages[0].misalignment, np.array([0.1, -0.2]) * np.pi / 180)
    np.testing.assert_allclose(vehicle.stages[0].engine_out_time, 50.0, rtol=0)
    assert 50.0 in set(np.asarray(vehicle.jump_times()).tolist())


def test_actuator_holds_while_the_engine_is_off_and_the_next_stage_starts_centred():
    # A constant gimbal command: the actuator follows it while a stage burns, holds where it
    # was through the coast (its derivative is zero, so it is bitwise constant), and the next
    # stage's engine starts centred. With a 10 ms lag, a lag that kept integrating through the
    # coasts would bound the step to ~35 ms (Tsit5's stability): ~500 steps for the last 17 s
    # of coast. Held, they take a few.
    env = _environment()
    vehicle = _vehicle(delta=0.02, kappa=0.5)
    for k in range(2):
        # Inertia 1e9 x: the deflected thrust's torque must not spin the vehicle (a spin
        # would set the steps instead).
        mp = vehicle.stages[k].massprops
        vehicle = eqx.tree_at(
            lambda v, k=k: (
                v.stages[k].actuator.time_constant,
                v.stages[k].massprops.inertia_empty,
                v.stages[k].massprops.inertia_full,
            ),
            vehicle,
            (jnp.asarray(1e-2), mp.inertia_empty * 1e9, mp.inertia_full * 1e9),
        )
    y0 = _pad(env, vehicle)
    short, traj = (_run(vehicle, env, y0, TS, jnp.asarray(t)) for t in (43.0, T1))
    assert traj.status_name() == "ok" and short.status_name() == "ok"
    ev = traj.events
    # What the actuator settles to: the command after its smooth cone limit.
    command = vehicle.stages[0].actuator.limit(
        jnp.stack(lj.tvc.pitch_yaw_from_delta_kappa(0.02, 0.5))
    )
    gimbal = np.asarray(traj.ys.extra)
    t = np.asarray(TS)
    in_coast = (t > float(ev["burnout_1"].t)) & (t < float(ev["separation_1"].t))
    after = t > float(ev["burnout_2"].t)
    assert in_coast.sum() >= 3 and after.sum() >= 30
    np.testing.assert_allclose(ev["burnout_1"].state.extra, command, rtol=1e-9)
    np.testing.assert_array_equal(
        gimbal[in_coast], np.broadcast_to(ev["burnout_1"].state.extra, (in_coast.sum(), 2))
    )
    np.testing.assert_array_equal(ev["separation_1"].state.extra, np.zeros(2))
    np.testing.assert_allclose(ev["burnout_2"].state.extra, command, rtol=1e-9)
    np.testing.assert_array_equal(
        gimbal[after], np.broadcast_to(ev["burnout_2"].state.extra, (after.sum(), 2))
    )
    extra_steps = int(traj.num_steps) - int(short.num_steps)
    assert 0 < extra_steps < 100, extra_steps


# --- Known problem in simulate.py --------------------------------------------------------------


def test_burnout_recorded_when_stage_separates_at_once():
    traj = _fly(_vehicle(coast=0.0), _environment())
    assert bool(traj.events["separation_1"].occurred)
    np.testing.assert_allclose(traj.events["separation_1"].t, 20.0, rtol=0, atol=1e-9)
    assert bool(traj.events["burnout_1"].occurred)
    np.testing.assert_allclose(traj.events["burnout_1"].t, 20.0, rtol=0, atol=1e-9)


def test_vehicle_file_tabulated_mass_properties():
    data = _falcon9_data()
    m_full, m_empty = 570_000.0, 570_000.0 - 408_240.0
    _stage(data)["mass"] = {
        "masses_kg": [m_empty, 300_000.0, m_full],
        "cg_m": [[40.0, 0, 0], [33.0, 0, 0], [28.0, 0, 0]],
        "inertia_kg_m2": [[3.4e4, 6.0e6, 6.0e6], [7.0e4, 1.2e7, 1.2e7], [1.2e5, 2.1e7, 2.1e7]],
    }
    props = parse_scenario(copy.deepcopy(data)).vehicle.stages[0].massprops
    np.testing.assert_allclose(props.cg(300_000.0), [33.0, 0, 0])
    np.testing.assert_allclose(np.diag(props.inertia(m_full)), [1.2e5, 2.1e7, 2.1e7])
    _stage(data)["mass"]["masses_kg"] = [200_000.0, 300_000.0, m_full]  # misses burnout mass
    with pytest.raises(ScenarioError, match=r"mass\.masses_kg must cover"):
        parse_scenario(copy.deepcopy(data))


def test_motion_events_cannot_fire_while_the_vehicle_is_held_on_the_pad():
    # The held vehicle's geodetic altitude and vertical speed are round-off (~1e-9 m,
    # ~1e-14 m/s) whose sign changes fired the ground impact (ending the flight on the pad)
    # and the apogee. Here the vehicle never lifts off: neither happens, at any latitude.
    env = _environment(omega=WGS84_OMEGA, mu=WGS84_MU)
    vehicle = _vehicle(thrust=1000.0)
    events = (lj.GroundImpact(), lj.Apogee(), lj.AltitudeCrossing(0.0, "zero", direction=None))
    for latitude in (0.0, LATITUDE, np.deg2rad(45.0), np.deg2rad(-33.3)):
        y0 = _pad(env, vehicle, latitude)
        traj = lj.simulate(vehicle, env, y0, t1=T1, ts=TS, events=events, tolerance=TOL)
        assert traj.status_name() == "ok" and float(traj.t_final) == T1
        for name in ("ground_impact", "apogee", "zero", "liftoff"):
            assert not bool(traj.events[name].occurred), (latitude, name)


def test_a_vehicle_started_in_flight_flies_whatever_its_thrust_to_weight():
    """An upper stage started from a separation state with T/W = 0.5 is in flight (phase 1)
    from t0, not held to the Earth as on a pad (before: it moved in a straight line, without
    gravity or thrust): against scipy's integration of the point-mass equations, the nose
    fixed in inertial space, thrust along it."""
    from scipy.integrate import solve_ivp

    env = _environment(mu=WGS84_MU)  # not rotating: ECI = ECEF, vacuum
    y0 = lj.initial_state(
        env,
        latitude=0.0,
        longitude=0.0,
        altitude=200e3,
        mass=M_FULL[0],
        velocity_ned=(0.0, 7000.0, 0.0),
        euler_ned=(np.pi / 2, 0.0, 0.0),
        extra=jnp.zeros(2),
    )  # fmt: skip  (the nose east, along the velocity)
    g0 = WGS84_MU / float(jnp.sum(y0.r_i**2))
    thrust = 0.5 * M_FULL[0] * g0 / N_ENGINES[0]  # per engine: T/W = 0.5
    vehicle = _vehicle(thrust=thrust)
    ts = jnp.linspace(0.0, 15.0, 4)
    traj = _run(vehicle, env, y0, ts, t1=15.0)
    assert traj.status_name() == "ok" and np.all(np.asarray(traj.phases) == 1)
    nose = np.asarray(lj.quaternion.dcm_from_quat(y0.q_ib))[:, 0]
    mdot = N_ENGINES[0] * MDOT[0]

    def rhs(t, s):
        r, v, m = s[:3], s[3:6], s[6]
        a = -WGS84_MU * r / np.linalg.norm(r) ** 3 + N_ENGINES[0] * thrust / m * nose
        return np.concatenate([v, a, [-mdot]])

    s0 = np.concatenate([np.asarray(y0.r_i), np.asarray(y0.v_i), [M_FULL[0]]])
    ref = solve_ivp(rhs, (0.0, 15.0), s0, t_eval=np.asarray(ts), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(np.asarray(traj.ys.r_i), ref.y[:3].T, rtol=0, atol=1e-3)
    np.testing.assert_allclose(np.asarray(traj.ys.v_i), ref.y[3:6].T, rtol=0, atol=1e-5)
