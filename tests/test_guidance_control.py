"""Guidance and attitude control: the default closed-loop Falcon 9 ascent, wind, gradients.

References are closed forms and physics, not earlier output:

- the default flight (built-in `falcon9_ft`, 200 s): lift-off at t = 0 with
  T/W = 9 x 845 kN / (570 t x g) = 1.36, burnout at m_prop / (n m_dot) = 408 240 / 2520 =
  162 s, max-Q in the transonic / low-supersonic region, small incidence in still air, the
  gimbal inside its cone, a gravity turn whose flight-path angle only falls;
- a steady crosswind and a wind shear: the PD law holds the attitude (its quasi-steady error
  is the wind's moment over the stiffness J omega_n^2) and the vehicle burns out; with the
  gimbal held at zero (`ZeroGimbal`) the aerodynamically unstable vehicle departs;
- (gradients through the closed loop: tests/test_tuning_falcon.py);
- unit checks of the commanded attitude, the gravity-turn geometry, the moment law and its
  gimbal allocation through M = (r_g - r_cg) x T u, gain schedules, input errors, the
  [vehicle.control] table errors, and `launchjax run`.

Flights of one structure share one compilation (`Scenario.simulate` is `eqx.filter_jit`): the
two wind cases use `WindProfile`s of the same size, so they compile once with the controller
and once without it.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import re
import tomllib
import types

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax
from launchjax import cli
from launchjax import quaternion as quat
from launchjax.control import AttitudeController, Schedule
from launchjax.dynamics import conditions
from launchjax.guidance import (
    GravityTurn,
    LinearTangent,
    PitchProgram,
    SequencedGuidance,
    commanded_dcm,
)
from launchjax.launch_site import LaunchSite
from launchjax.scenario import ScenarioError, load_scenario, parse_scenario
from launchjax.tvc import TVCInfo, ZeroGimbal, thrust_direction_from_pitch_yaw

DEG = np.pi / 180.0
G0 = 9.80665
PATH = cli.builtin_scenarios()["falcon9_ft"]


def _numpy(traj) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in traj.channels().items()}


@eqx.filter_jit
def _attitude_errors(traj):
    """The controller's attitude error [rad] (body axes) at the saved states, (n, 3)."""
    cmd = traj.vehicle.command
    return jax.vmap(cmd.attitude_error)(traj.ts, traj.ys, traj.diagnostics())


@eqx.filter_jit
def _inertia(traj):
    return traj.diagnostics().inertia_b


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(PATH)


@pytest.fixture(scope="module")
def nominal(scenario):
    traj = scenario.simulate()
    return traj, _numpy(traj)


# --- the default flight -------------------------------------------------------------------


def test_default_flight_lifts_off_at_once_and_burns_out_at_162_s(scenario, nominal):
    traj, ch = nominal
    assert traj.status_name() == "ok"
    assert bool(np.all(np.asarray(traj.valid)))
    for name, value in ch.items():
        assert np.all(np.isfinite(value)), name
    stage = scenario.vehicle.stages[0]
    # Lift-off at t = 0: thrust exceeds weight on the pad (9 Merlins at sea level).
    assert bool(traj.events["liftoff"].occurred) and float(traj.events["liftoff"].t) == 0.0
    assert ch["thrust_n"][0] == pytest.approx(9 * 845e3, rel=1e-9)
    t_over_w = ch["thrust_n"][0] / (ch["mass_kg"][0] * ch["gravity_m_s2"][0])
    assert t_over_w == pytest.approx(9 * 845e3 / (570e3 * G0), abs=0.005)
    assert t_over_w == pytest.approx(1.36, abs=0.005)
    # Burnout when the propellant is spent: m_prop / (n m_dot) = 408 240 / (9 x 280) = 162 s.
    burnout = traj.events["burnout_1"]
    assert float(stage.burn_time()) == pytest.approx(162.0, rel=1e-12)
    assert bool(burnout.occurred)
    assert float(burnout.t) == pytest.approx(162.0, abs=1e-6)
    assert float(burnout.state.m) == pytest.approx(570e3 - 408240.0, abs=1e-3)
    assert not bool(traj.events["ground_impact"].occurred)


def test_default_flight_max_q_incidence_and_gimbal(scenario, nominal):
    traj, ch = nominal
    t_q, q = (float(x) for x in traj.peak("qbar_pa"))
    mach_q = float(np.interp(t_q, ch["time_s"], ch["mach"]))
    # Max-Q where a launcher has it: transonic / low supersonic, a few tens of kPa.
    assert 0.8 < mach_q < 1.6, mach_q
    assert 20e3 < q < 45e3, q
    assert float(traj.events["tower_clear"].t) < t_q < 162.0
    # Still air: the zero-alpha gravity turn keeps the incidence small all the way.
    assert ch["alpha_total_rad"].max() < 2.0 * DEG
    delta_max = float(scenario.vehicle.stages[0].actuator.delta_max)
    assert ch["gimbal_delta_rad"].max() <= delta_max
    # The controller tracks the guidance closely without wind.
    powered = ch["time_s"] <= 162.0
    err = np.linalg.norm(np.asarray(_attitude_errors(traj)), axis=1)
    assert err[powered].max() < 0.5 * DEG


def test_default_flight_rises_vertically_then_turns_in_the_launch_plane(scenario, nominal):
    traj, ch = nominal
    t = ch["time_s"]
    law = scenario.vehicle.command.guidance
    kick, kick_end = float(law.kick_time), float(law.kick_time + law.kick_duration)
    up = -ch["v_d_m_s"]
    # Before the kick the guidance holds the local up: the thrust is vertical and the
    # horizontal (Earth-relative) velocity comes only from the Coriolis drift, westward at
    # the equator (dv_w/dt = 2 omega_E v_up with v_up = a t gives v_w = omega_E t v_up), and
    # the J3 term of gravity, the one zonal term with a horizontal (north) part on the
    # equator: g_N = (3/2) J3 mu / a^2 (-3.7e-5 m/s^2, southward).
    rise = (t > 0.0) & (t <= kick)
    omega = float(scenario.env.omega)
    np.testing.assert_allclose(-ch["v_e_m_s"][rise], omega * t[rise] * up[rise], rtol=0.05)
    grav = scenario.env.gravity
    g_north = 1.5 * float(grav.j[1]) * float(grav.mu) / float(grav.radius) ** 2
    np.testing.assert_allclose(ch["v_n_m_s"][rise], g_north * t[rise], rtol=0.05)
    # The gravity turn: d(gamma)/dt = -(g/V - V/r) cos(gamma) < 0 while V^2 < g r, so the
    # flight-path angle only falls, from the moment the eastward tilt of the kick overtakes
    # the westward drift (gamma, taken in the direction of motion, passes 90 deg just after
    # the kick) through burnout.
    turn = (t >= kick + 2.0) & (t <= 162.0)
    assert np.all(np.diff(ch["flight_path_angle_rad"][turn]) < 0.0)
    assert ch["flight_path_angle_rad"][turn][0] > 89 * DEG
    # ... in the launch plane, due east from the equator.
    assert np.all(np.abs(ch["latitude_rad"]) < 1e-3 * DEG)
    east = (t >= kick_end) & (t <= 162.0)
    assert np.all(np.abs(ch["heading_rad"][east] - 90 * DEG) < 0.1 * DEG)
    assert np.all(np.diff(ch["downrange_m"][t >= kick_end]) > 0.0)


# --- wind: the controller holds, the uncontrolled vehicle departs ---------------------------

# Both winds are NED profiles of 3 knots (one compiled structure). A crosswind on the
# eastward launch: 25 m/s from the north (blowing south) at every height. A shear: calm at
# the ground, 50 m/s from the east (a headwind, blowing west) at 11 km, 10 m/s at 20 km.
WINDS = {
    "crosswind": launchjax.WindProfile(
        [0.0, 11e3, 20e3], [[-25.0, 0.0, 0.0], [-25.0, 0.0, 0.0], [-25.0, 0.0, 0.0]]
    ),
    "shear": launchjax.WindProfile(
        [0.0, 11e3, 20e3], [[0.0, 0.0, 0.0], [0.0, -50.0, 0.0], [0.0, -10.0, 0.0]]
    ),
}


def _air_referenced(vehicle):
    """The vehicle with its gravity turn following the full air-relative velocity."""
    g = vehicle.command.guidance
    turn = GravityTurn(
        g.plane_normal_i,
        g.kick_time,
        g.kick_angle,
        g.kick_duration,
        g.blend_duration,
        "air",
        in_plane=False,
    )
    return eqx.tree_at(lambda v: v.command.guidance, vehicle, turn)


@pytest.fixture(scope="module")
def windy(scenario):
    """name -> (controlled (traj, channels, attitude errors), uncontrolled (traj, channels)),
    the controlled flights with the zero-incidence (air-referenced) gravity turn."""
    off = eqx.tree_at(lambda v: v.command, scenario.vehicle, ZeroGimbal())
    air = _air_referenced(scenario.vehicle)
    out = {}
    for name, wind in WINDS.items():
        env = eqx.tree_at(lambda e: e.wind, scenario.env, wind)
        flown = dataclasses.replace(scenario, env=env, vehicle=air).simulate()
        errors = np.asarray(_attitude_errors(flown))
        loose = dataclasses.replace(scenario, env=env, vehicle=off).simulate()
        out[name] = ((flown, _numpy(flown), errors), (loose, _numpy(loose)))
    return out


@pytest.mark.parametrize("name", sorted(WINDS))
def test_controller_holds_attitude_in_wind_through_burnout(scenario, windy, name):
    (traj, ch, err), _ = windy[name]
    assert traj.status_name() == "ok"
    burnout = traj.events["burnout_1"]
    assert bool(burnout.occurred) and float(burnout.t) == pytest.approx(162.0, abs=1e-6)
    assert not bool(traj.events["ground_impact"].occurred)
    t = ch["time_s"]
    powered = t <= float(burnout.t)
    # After burnout there is no thrust, hence no control authority: the unpowered,
    # aerodynamically unstable stage tumbles in the remaining dynamic pressure. The bounds are
    # for the powered flight, where the control law acts.
    for value in ch.values():
        assert np.all(np.isfinite(value[powered]))
    # Attitude error < 4 deg: the PD law's quasi-steady error is the wind's moment over its
    # stiffness, |M_aero| / (J omega_n^2) <= 2.1e6 N m / (2.1e7 kg m^2 x 4 s^-2) = 1.5 deg
    # (25 m/s across the standing vehicle: q = 383 Pa, C_N(90 deg) = 19, arm 28 m), plus the
    # lag 2 zeta / omega_n x command rate (0.2 deg for the kick); 4 deg leaves margin.
    e = np.linalg.norm(err, axis=1)
    assert e[powered].max() < 4.0 * DEG, e[powered].max() / DEG
    # Incidence: at low speed alpha_t is the wind's angle atan(w / V), up to 90 deg on the pad
    # (the air crosses the standing vehicle), whatever the control. Once the guidance
    # commands zero incidence (after the kick and blend, t >= 28 s) alpha_t is the attitude
    # error's lateral part: < 3 deg, through max-Q.
    cmd = scenario.vehicle.command.guidance
    t_blend = float(cmd.kick_time + cmd.kick_duration + cmd.blend_duration)
    tracked = powered & (t >= t_blend)
    assert ch["alpha_total_rad"][tracked].max() < 3.0 * DEG
    t_q = float(traj.peak("qbar_pa")[0])
    assert t_blend < t_q < float(burnout.t)
    delta_max = float(scenario.vehicle.stages[0].actuator.delta_max)
    assert ch["gimbal_delta_rad"].max() <= delta_max


def test_crosswind_attitude_error_is_the_quasi_steady_pd_balance(windy):
    """During the vertical rise in a steady crosswind the lateral error settles where the
    PD stiffness balances the aerodynamic moment: |e_yz| = |M_aero,yz| / (J omega_n^2)."""
    (traj, ch, err), _ = windy["crosswind"]
    inertia = np.asarray(_inertia(traj))
    t = ch["time_s"]
    rise = (t >= 3.0) & (t <= 8.0)
    m_aero = np.hypot(ch["aero_moment_by_n_m"], ch["aero_moment_bz_n_m"])
    stiffness = inertia[:, 1, 1] * 2.0**2
    expected = m_aero[rise] / stiffness[rise]
    measured = np.hypot(err[rise, 1], err[rise, 2])
    assert expected.min() > 1.0 * DEG  # a real disturbance
    np.testing.assert_allclose(measured, expected, rtol=0.1)


@pytest.mark.parametrize("name", sorted(WINDS))
def test_without_control_the_vehicle_departs(windy, name):
    _, (traj, ch) = windy[name]
    valid = np.asarray(traj.valid)
    impact = traj.events["ground_impact"]
    early_impact = bool(impact.occurred) and float(impact.t) < 162.0
    tumbles = ch["alpha_total_rad"][valid].max() > 30 * DEG
    assert early_impact or tumbles
    assert not bool(traj.events["burnout_1"].occurred)
    # Both happen here: the 25 m/s crosswind topples it within 10 s of lift-off; in the
    # shear it weathercocks backwards (alpha_t > 150 deg) and falls.
    assert early_impact and traj.status_name() == "event"


def test_air_referenced_gravity_turn_follows_a_crosswind(windy):
    """The zero-incidence turn steers with the air: a 25 m/s crosswind tilts the air-relative
    velocity by 8-14 deg at 100-170 m/s when the turn blends to it, and the heading follows."""
    (traj, ch, _), _ = windy["crosswind"]
    powered = ch["time_s"] <= 162.0
    assert abs(ch["heading_rad"][powered][-1] - 90 * DEG) > 10 * DEG


@pytest.fixture(scope="module")
def crosswind_earth(scenario):
    """The default (Earth-referenced) gravity turn in the 25 m/s crosswind."""
    env = eqx.tree_at(lambda e: e.wind, scenario.env, WINDS["crosswind"])
    traj = dataclasses.replace(scenario, env=env).simulate()
    return traj, _numpy(traj)


def test_earth_referenced_gravity_turn_holds_its_azimuth_in_a_crosswind(scenario, crosswind_earth):
    """The default turn follows the Earth-relative velocity: the wind gives incidence, held
    by the controller, not steering. Heading stays on the 90 deg azimuth and, after the blend,
    alpha_t is the wind's angle atan(w / V_air) plus the PD attitude error."""
    traj, ch = crosswind_earth
    assert scenario.vehicle.command.guidance.reference == "earth"
    assert traj.status_name() == "ok"
    burnout = traj.events["burnout_1"]
    assert bool(burnout.occurred) and float(burnout.t) == pytest.approx(162.0, abs=1e-6)
    t = ch["time_s"]
    powered = t <= 162.0
    assert abs(ch["heading_rad"][powered][-1] - 90 * DEG) < 1.0 * DEG
    g = scenario.vehicle.command.guidance
    tracked = powered & (t >= float(g.kick_time + g.kick_duration + g.blend_duration))
    wind_angle = np.arctan2(25.0, ch["airspeed_m_s"][tracked])
    assert np.all(ch["alpha_total_rad"][tracked] <= wind_angle + 2.0 * DEG)
    assert ch["alpha_total_rad"][tracked].max() > 2.0 * DEG  # the wind is felt as incidence


# --- gradients through the closed loop ------------------------------------------------------
# tests/test_tuning_falcon.py: the tuning loss of this ascent w.r.t. the gain, the kick angle
# and time, and the mass flow, against central finite differences.


# --- commanded attitude and guidance geometry -----------------------------------------------


def test_commanded_dcm_is_a_rotation_with_x_along_d_and_z_in_the_plane():
    rng = np.random.default_rng(7)
    for _ in range(20):
        p = rng.normal(size=3)
        p /= np.linalg.norm(p)
        d = rng.normal(size=3) * rng.uniform(0.1, 10.0)
        c = np.asarray(commanded_dcm(jnp.asarray(d), jnp.asarray(p)))
        np.testing.assert_allclose(c.T @ c, np.eye(3), atol=1e-14)
        assert np.linalg.det(c) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(c[:, 0], d / np.linalg.norm(d), atol=1e-15)
        # Roll reference: body y towards -p (the right of the flight plane), so body z lies
        # in the plane (perpendicular to its normal) and y in the plane of p and d.
        assert abs(c[:, 2] @ p) < 1e-14
        assert c[:, 1] @ p < 0.0
        y = -p + (p @ c[:, 0]) * c[:, 0]
        np.testing.assert_allclose(c[:, 1], y / np.linalg.norm(y), atol=1e-14)
        # For d in the plane, body y is exactly -p.
        d_in = d - (d @ p) * p
        c_in = np.asarray(commanded_dcm(jnp.asarray(d_in), jnp.asarray(p)))
        np.testing.assert_allclose(c_in[:, 1], -p, atol=1e-14)


def test_on_the_pad_the_commanded_attitude_is_the_launch_site_attitude(scenario):
    """Zero attitude error at lift-off: guidance and launch site agree on the attitude."""
    y0 = scenario.y0
    cond = conditions(scenario.t0, y0, scenario.env)
    c_cmd = np.asarray(scenario.vehicle.command.guidance.dcm(scenario.t0, y0, cond))
    np.testing.assert_allclose(c_cmd, np.asarray(quat.dcm_from_quat(y0.q_ib)), atol=1e-12)
    e = scenario.vehicle.command.attitude_error(scenario.t0, y0, cond)
    assert float(jnp.linalg.norm(e)) < 1e-12


def _local_axes_ecef(lat, lon):
    """(geodetic up, north, east) unit vectors in ECEF, closed form."""
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return (
        np.array([cl * co, cl * so, sl]),
        np.array([-sl * co, -sl * so, cl]),
        np.array([-so, co, 0.0]),
    )


def test_gravity_turn_rises_along_up_then_kicks_towards_the_azimuth():
    env = launchjax.Environment(omega=0.0)  # ECI = ECEF at all times: closed forms apply
    lat, lon, azimuth = 28.5 * DEG, -80.6 * DEG, 60.0 * DEG
    site = LaunchSite(latitude=lat, longitude=lon, azimuth=azimuth)
    p = site.plane_normal_i(env)
    law = GravityTurn(
        p, kick_time=8.0, kick_angle=4.0 * DEG, kick_duration=10.0, blend_duration=6.0
    )
    v_ned = np.array([30.0, 60.0, -300.0])
    y = launchjax.initial_state(
        env, latitude=lat, longitude=lon, altitude=500.0, mass=1e5, velocity_ned=v_ned
    )
    up, north, east = _local_axes_ecef(lat, lon)
    ahead = np.cos(azimuth) * north + np.sin(azimuth) * east
    np.testing.assert_allclose(np.asarray(p), np.cross(up, ahead), atol=1e-14)

    def direction(t):
        return np.asarray(law.direction(t, y, conditions(t, y, env)))

    for t in (0.0, 4.0, 8.0):
        np.testing.assert_allclose(direction(t), up, atol=1e-14)
    for s in (0.25, 0.5, 1.0):
        d = direction(8.0 + 10.0 * s)
        theta = np.pi / 2 - s * 4.0 * DEG  # elevation above the local horizontal
        np.testing.assert_allclose(d, np.cos(theta) * ahead + np.sin(theta) * up, atol=1e-14)
        assert np.arccos(np.clip(d @ up, -1, 1)) == pytest.approx(s * 4.0 * DEG, rel=1e-9)
        assert abs(d @ np.asarray(p)) < 1e-14
    # After the blend: along the velocity's projection on the launch plane (the default), or
    # along the full velocity (in_plane=False); still air and a non-rotating Earth, so the
    # Earth- and air-relative velocities are one.
    c_en = np.stack([north, east, -up], axis=1)
    v = c_en @ v_ned
    n = np.asarray(p) / np.linalg.norm(p)
    v_plane = v - (v @ n) * n
    full = {
        reference: GravityTurn(p, 8.0, 4.0 * DEG, 10.0, 6.0, reference, in_plane=False)
        for reference in ("earth", "air")
    }
    for t in (24.0, 100.0):
        np.testing.assert_allclose(direction(t), v_plane / np.linalg.norm(v_plane), atol=1e-14)
        assert abs(direction(t) @ n) < 1e-14
        for law3d in full.values():
            d3 = np.asarray(law3d.direction(t, y, conditions(t, y, env)))
            np.testing.assert_allclose(d3, v / np.linalg.norm(v), atol=1e-14)
    np.testing.assert_allclose(np.asarray(law.jump_times()), [8.0, 18.0, 24.0])


def test_pitch_program_and_linear_tangent_steer_in_the_plane():
    env = launchjax.Environment(omega=0.0)
    lat, lon, azimuth = 10.0 * DEG, 20.0 * DEG, 100.0 * DEG
    p = LaunchSite(latitude=lat, longitude=lon, azimuth=azimuth).plane_normal_i(env)
    y = launchjax.initial_state(env, latitude=lat, longitude=lon, altitude=0.0, mass=1.0)
    cond = conditions(0.0, y, env)
    up, north, east = _local_axes_ecef(lat, lon)
    ahead = np.cos(azimuth) * north + np.sin(azimuth) * east
    program = PitchProgram(p, [0.0, 10.0, 30.0], [90 * DEG, 80 * DEG, 40 * DEG])
    theta = 60 * DEG  # halfway between the knots at 10 s and 30 s
    expected = np.cos(theta) * ahead + np.sin(theta) * up
    np.testing.assert_allclose(np.asarray(program.direction(20.0, y, cond)), expected, atol=1e-14)
    np.testing.assert_allclose(np.asarray(program.jump_times()), [0.0, 10.0, 30.0])
    tangent = LinearTangent(p, t0=5.0, tan_theta0=1.0, rate=-0.01)
    theta = np.arctan(1.0 - 0.01 * 20.0)
    expected = np.cos(theta) * ahead + np.sin(theta) * up
    np.testing.assert_allclose(np.asarray(tangent.direction(25.0, y, cond)), expected, atol=1e-14)


# --- the moment law and its gimbal allocation ------------------------------------------------


def _controller_case(error_b, rate_error_b, t=5.0):
    """A controller on the default falcon9_ft pad geometry, and a state whose attitude is
    the commanded one rotated by the rotation vector `error_b` (body axes)."""
    scenario = load_scenario(PATH)
    law = scenario.vehicle.command
    law = eqx.tree_at(lambda c: c.omega_n, law, Schedule((0.0, 10.0), (1.5, 2.5)))
    law = eqx.tree_at(lambda c: c.zeta, law, Schedule((0.0, 10.0), (0.5, 0.9)))
    y0, env = scenario.y0, scenario.env
    cond0 = conditions(t, y0, env)
    q_cmd = quat.quat_from_dcm(law.guidance.dcm(t, y0, cond0))  # vertical rise: up only
    q = quat.qmul(q_cmd, quat.quat_from_rotation_vector(jnp.asarray(error_b)))
    c_ib = quat.dcm_from_quat(q)
    w_ref = c_ib.T @ jnp.array([0.0, 0.0, float(law.omega_e)])
    state = eqx.tree_at(lambda s: (s.q_ib, s.w_b), y0, (q, w_ref + jnp.asarray(rate_error_b)))
    return law, state, conditions(t, state, env)


def test_moment_law_is_inertia_scaled_pd_on_the_quaternion_error():
    error = np.array([0.004, -0.02, 0.03])  # rad
    rate = np.array([0.001, 0.002, -0.003])  # rad/s
    law, state, cond = _controller_case(error, rate)
    angle = np.linalg.norm(error)
    e_expected = 2.0 * np.sin(angle / 2.0) * error / angle  # quat_error of that rotation
    np.testing.assert_allclose(
        np.asarray(law.attitude_error(5.0, state, cond)), e_expected, rtol=1e-9
    )
    inertia = np.diag([1.2e5, 2.1e7, 2.2e7])
    wn, z = 2.0, 0.7  # the schedules at t = 5 s (halfway along both)
    wr, zr = 1.0, 0.7  # roll: the scenario's constants
    gain_p = np.array([wr**2, wn**2, wn**2])
    gain_d = np.array([2 * zr * wr, 2 * z * wn, 2 * z * wn])
    expected = -inertia @ (gain_p * e_expected + gain_d * rate)
    moment = np.asarray(law.moment(5.0, state, cond, jnp.asarray(inertia)))
    np.testing.assert_allclose(moment, expected, rtol=1e-9)


@pytest.mark.parametrize(
    "error", [(0.0, 0.01, 0.0), (0.0, 0.0, -0.02), (0.01, -0.015, 0.02), (0.0, 1e-7, 2e-7)]
)
def test_allocation_within_authority_produces_the_requested_moment(error):
    law, state, cond = _controller_case(np.asarray(error), np.array([0.0, 0.001, -0.0005]))
    thrust, arm, delta_max = 7.605e6, 27.0, 5.0 * DEG
    lever = np.array([-arm, 0.0, 0.0])
    inertia = np.diag([1.2e5, 2.1e7, 2.1e7])
    info = TVCInfo(
        jnp.asarray(thrust), jnp.asarray(lever), jnp.asarray(inertia), jnp.asarray(delta_max)
    )
    want = np.asarray(law.moment(5.0, state, cond, jnp.asarray(inertia)))
    assert np.hypot(want[1], want[2]) / (arm * thrust) < np.sin(delta_max)  # within authority
    gimbal, roll = law(5.0, state, cond, info)
    u = np.asarray(thrust_direction_from_pitch_yaw(gimbal[0], gimbal[1]))
    got = np.cross(lever, thrust * u)  # M = (r_g - r_cg) x T u
    np.testing.assert_allclose(got[1:], want[1:], rtol=1e-9, atol=1e-9 * np.abs(want[1:]).max())
    assert abs(got[0]) < 1e-6  # thrust through the axis gives no roll
    assert float(roll) == pytest.approx(want[0], rel=1e-12)


def test_allocation_beyond_authority_saturates_along_the_request():
    law, state, cond = _controller_case(np.array([0.0, 0.8, -1.2]), np.zeros(3))
    thrust, arm, delta_max = 7.605e6, 27.0, 5.0 * DEG
    lever = np.array([-arm, 0.0, 0.0])
    inertia = np.diag([1.2e5, 2.1e7, 2.1e7])
    info = TVCInfo(
        jnp.asarray(thrust), jnp.asarray(lever), jnp.asarray(inertia), jnp.asarray(delta_max)
    )
    want = np.asarray(law.moment(5.0, state, cond, jnp.asarray(inertia)))
    assert np.hypot(want[1], want[2]) / (arm * thrust) > 3 * np.sin(delta_max)
    gimbal, _ = law(5.0, state, cond, info)
    u = np.asarray(thrust_direction_from_pitch_yaw(gimbal[0], gimbal[1]))
    got = np.cross(lever, thrust * u)
    # Limited below sin(2 delta_max) (the actuator then limits the cone to delta_max) ...
    assert np.hypot(u[1], u[2]) < np.sin(2 * delta_max)
    assert np.hypot(u[1], u[2]) > np.sin(delta_max)
    # ... in the requested direction.
    cos = (got[1:] @ want[1:]) / (np.linalg.norm(got[1:]) * np.linalg.norm(want[1:]))
    assert cos == pytest.approx(1.0, abs=1e-12)
    # No thrust, no authority: the gimbal is centred.
    idle = TVCInfo(jnp.asarray(0.0), jnp.asarray(lever), jnp.asarray(inertia), info.delta_max)
    np.testing.assert_array_equal(np.asarray(law(5.0, state, cond, idle)[0]), [0.0, 0.0])


# --- schedules and input errors ---------------------------------------------------------------


def _cond_with_qbar(qbar):
    return types.SimpleNamespace(air=types.SimpleNamespace(qbar=jnp.asarray(qbar)))


def test_schedules_interpolate_over_time_and_dynamic_pressure():
    by_time = Schedule((0.0, 10.0, 30.0), (1.0, 3.0, 2.0))
    for t, want in ((-5.0, 1.0), (0.0, 1.0), (5.0, 2.0), (20.0, 2.5), (30.0, 2.0), (99.0, 2.0)):
        assert float(by_time(t, None)) == pytest.approx(want, rel=1e-14)
    np.testing.assert_array_equal(np.asarray(by_time.jump_times()), [0.0, 10.0, 30.0])
    by_q = Schedule((0.0, 2e4, 4e4), (2.0, 1.0, 0.5), variable="qbar")
    for q, want in ((0.0, 2.0), (1e4, 1.5), (3e4, 0.75), (9e4, 0.5)):
        assert float(by_q(123.0, _cond_with_qbar(q))) == pytest.approx(want, rel=1e-14)
    assert by_q.jump_times().shape == (0,)
    assert float(Schedule.constant(3.5)(1e3, None)) == 3.5


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: Schedule((0.0, 1.0), (1.0, 1.0), variable="mach"), "variable"),
        (lambda: Schedule((0.0, 0.0), (1.0, 1.0)), "knots"),
        (lambda: Schedule((1.0, 0.0), (1.0, 1.0)), "knots"),
        (lambda: Schedule((0.0, 1.0, 2.0), (1.0, 1.0)), "values"),
        (lambda: Schedule((0.0, 1.0), (1.0, -1.0)), "values"),
        (lambda: Schedule((0.0, np.nan), (1.0, 1.0)), "knots"),
        (lambda: GravityTurn([np.nan, 0.0, 1.0]), "plane_normal_i"),
        (lambda: GravityTurn([0.0, 0.0, 1.0], kick_time=-1.0), "kick_time"),
        (lambda: GravityTurn([0.0, 0.0, 1.0], kick_angle=np.nan), "kick_angle"),
        (lambda: GravityTurn([0.0, 0.0, 1.0], kick_duration=0.0), "kick_duration"),
        (lambda: GravityTurn([0.0, 0.0, 1.0], blend_duration=-2.0), "blend_duration"),
        (lambda: PitchProgram([0.0, 0.0, 1.0], [0.0, 0.0], [1.0, 1.0]), "times"),
        (lambda: PitchProgram([0.0, 0.0, 1.0], [0.0, 1.0], [1.0]), "elevation"),
        (lambda: PitchProgram([0.0, 0.0, 1.0], [0.0, 1.0], [1.0, np.nan]), "elevation"),
        (lambda: PitchProgram([np.inf, 0.0, 1.0], [0.0, 1.0], [1.0, 1.0]), "plane_normal_i"),
        (lambda: LinearTangent([np.nan, 0.0, 1.0], 0.0, 1.0, 0.1), "plane_normal_i"),
        (lambda: LinearTangent([0.0, 0.0, 1.0], np.nan, 1.0, 0.1), "t0"),
        (lambda: LinearTangent([0.0, 0.0, 1.0], 0.0, np.inf, 0.1), "tan_theta0"),
        (lambda: LinearTangent([0.0, 0.0, 1.0], 0.0, 1.0, np.nan), "rate"),
        (lambda: SequencedGuidance(_TURN, _TURN, switch_time=np.nan), "switch_time"),
        (lambda: SequencedGuidance(_TURN, _TURN, 10.0, blend_duration=0.0), "blend_duration"),
        (lambda: AttitudeController("gravity turn"), "guidance"),
        (lambda: AttitudeController(_TURN, omega_n=2.0), "omega_n"),
        (lambda: AttitudeController(_TURN, zeta_roll=(0.7, 0.7)), "zeta_roll"),
        (lambda: AttitudeController(_TURN, omega_e=np.nan), "omega_e"),
    ],
)
def test_bad_inputs_raise_naming_the_argument(make, name):
    with pytest.raises(ValueError, match=rf"\b{name}\b"):
        make()


_TURN = GravityTurn([0.0, 0.0, 1.0])


# --- [vehicle.control] tables ---------------------------------------------------------------

DEFAULT_TOML = tomllib.loads(PATH.read_text())


def _with(edit):
    data = copy.deepcopy(DEFAULT_TOML)
    edit(data["vehicle"])
    return data


@pytest.mark.parametrize(
    "edit, key",
    [
        (lambda v: v["control"].update(type="pid"), "vehicle.control.type"),
        (lambda v: v["control"].update(omega_n_rad_s=-1.0), "vehicle.control.omega_n_rad_s"),
        (lambda v: v["control"].update(zeta="high"), "vehicle.control.zeta"),
        (lambda v: v["control"].update(gain=1.0), "vehicle.control.gain"),
        (
            lambda v: v["control"].update(omega_n_rad_s={"knots": [0.0, 0.0], "values": [1, 2]}),
            "vehicle.control.omega_n_rad_s",
        ),
        (
            lambda v: v["control"].update(
                omega_n_rad_s={"knots": [0.0, 1e4], "values": [1.0, 2.0], "variable": "mach"}
            ),
            "vehicle.control.omega_n_rad_s.variable",
        ),
        (
            lambda v: v["control"].update(zeta_roll={"knots": [0.0, 10.0], "values": [0.7]}),
            "vehicle.control.zeta_roll.values",
        ),
        (
            lambda v: v["control"]["guidance"].update(type="bang_bang"),
            "vehicle.control.guidance.type",
        ),
        (
            lambda v: v["control"]["guidance"].update(kick_angle_deg=60.0),
            "vehicle.control.guidance.kick_angle_deg",
        ),
        (
            lambda v: v["control"]["guidance"].update(kick_duration_s=0.0),
            "vehicle.control.guidance.kick_duration_s",
        ),
        (
            lambda v: v["control"]["guidance"].update(kick_tme_s=5.0),
            "vehicle.control.guidance.kick_tme_s",
        ),
        (lambda v: v.update(gimbal_command={"type": "zero"}), "vehicle.control"),
    ],
)
def test_control_table_errors_name_the_key(edit, key):
    with pytest.raises(ScenarioError, match=re.escape(key)):
        parse_scenario(_with(edit))


def test_control_table_reads_gain_schedules():
    def edit(v):
        v["control"]["omega_n_rad_s"] = {
            "knots": [0.0, 20e3, 40e3],
            "values": [2.0, 1.0, 1.5],
            "variable": "qbar",
        }

    law = parse_scenario(_with(edit)).vehicle.command
    assert law.omega_n.variable == "qbar"
    np.testing.assert_array_equal(np.asarray(law.omega_n.knots), [0.0, 20e3, 40e3])
    assert float(law.omega_n(0.0, _cond_with_qbar(10e3))) == pytest.approx(1.5)
    assert float(law.guidance.kick_angle) == pytest.approx(3.0 * DEG)


# --- launchjax run ------------------------------------------------------------------------------


def test_cli_run_prints_the_summary_and_writes_results(nominal, tmp_path, capsys):
    # `nominal` compiled the default flight: the CLI's run of it reuses that compilation.
    from scipy.io import netcdf_file

    from launchjax.plots import PANELS

    assert cli.main(["run", "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^status\s+ok\b", out, re.M), out
    assert re.search(r"^max q\s+\d+\.\d+ kPa at t = \d+\.\d+ s \(Mach \d\.\d+\)", out, re.M), out
    assert re.search(r"^event\s+burnout_1\s+t = 162\.0000 s", out, re.M), out
    stem = tmp_path / "falcon9_ft"
    summary = json.loads(stem.with_suffix(".json").read_text())
    assert summary["status"] == "ok"
    assert summary["events"]["burnout_1"]["t_s"] == pytest.approx(162.0, abs=1e-6)
    assert 20e3 < summary["max_q"]["qbar_pa"] < 45e3
    table = np.genfromtxt(stem.with_suffix(".csv"), delimiter=",", names=True)
    assert table["time_s"][-1] == pytest.approx(200.0)
    with netcdf_file(stem.with_suffix(".nc"), "r", mmap=False) as f:
        qbar = np.array(f.variables["qbar_pa"][:])
    np.testing.assert_allclose(qbar, table["qbar_pa"], rtol=1e-11, atol=1e-9)
    pngs = sorted((tmp_path / "plots").glob("falcon9_ft_*.png"))
    assert len(pngs) == len(PANELS)
    for png in pngs:
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
