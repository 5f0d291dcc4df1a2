"""The 6DOF vector field of a variable-mass rigid body over a rotating Earth.

State (`FlightState`): r_i ECI position of the CG [m], v_i inertial velocity in ECI [m/s],
q_ib scalar-first unit quaternion body -> ECI, w_b inertial angular velocity in body axes
[rad/s], m mass [kg], and `extra`, a PyTree of the vehicle's own states (controller,
actuators; empty by default).

Equations (DESIGN.md section 4; seed 000 eqs. 5, 9, 10; MATLAB "Custom Variable Mass 6DOF"):
    r_i'  = v_i
    v_i'  = C_ib F_b / m + g_i(r_i)
    q_ib' = 1/2 q_ib (x) [0, w_b] + k (1 - |q|^2) q_ib          (norm-stabilised)
    w_b'  = J^-1 (M_b - w_b x (J w_b) - J_dot w_b),  J_dot = (dJ/dm) m'
    m'    = m_dot (from the vehicle)
Air data: v_air_i = v_i - omega_E x r_i - C_ie wind_e, v_air_b = C_bi v_air_i; the body rate
relative to the air is w_b - C_bi omega_E. F_b and M_b come from the vehicle (aerodynamics,
propulsion) and M_b is about the current CG.

`evaluate` returns the derivative together with every intermediate quantity (`Diagnostics`);
`vector_field` keeps only the derivative, so XLA drops the rest from the solver's loop, and
`trajectory` recomputes the diagnostics from saved states with the same function.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float, Int, PyTree

from launchjax import quaternion as quat
from launchjax.aero import air_data
from launchjax.environment import Conditions, Environment
from launchjax.numerics import solve3
from launchjax.vehicle import AbstractVehicle, Loads

__all__ = [
    "FlightState",
    "Diagnostics",
    "conditions",
    "evaluate",
    "vector_field",
    "diagnostics",
    "QUATERNION_GAIN",
]

QUATERNION_GAIN = 1.0
"""Gain k [1/s] of the quaternion norm-stabilising term k (1 - |q|^2) q. It pulls |q| back
to 1 with time constant 1/(2k) without affecting the rotation it represents."""


class FlightState(eqx.Module):
    """The integrated state of one flight (see the module docstring for units and frames)."""

    r_i: Float[Array, "3"]
    v_i: Float[Array, "3"]
    q_ib: Float[Array, "4"]
    w_b: Float[Array, "3"]
    m: Float[Array, ""]
    extra: PyTree = eqx.field(default_factory=lambda: jnp.zeros(0))


class Diagnostics(Conditions):
    """Everything the vector field computes at one state, for outputs and events."""

    cg_b: Float[Array, "3"]  # CG position in body reference coordinates [m]
    inertia_b: Float[Array, "3 3"]  # inertia about the CG [kg m^2]
    loads: Loads
    phase: Int[Array, ""]  # flight-sequence phase
    held: Bool[Array, ""]  # held to the rotating Earth (on the pad)


def _frames(t, y: FlightState, env: Environment):
    """(C_ei, omega_i, C_ib) at (t, y): the Earth's rotation and the vehicle's attitude."""
    return env.dcm_ei(t), env.omega_i(), quat.dcm_from_quat(y.q_ib)


def conditions(t, y: FlightState, env: Environment) -> Conditions:
    """The environment at the vehicle: geodetic position, atmosphere, wind, air data, gravity."""
    c_ei, omega_i, c_ib = _frames(t, y, env)
    v_rel_i = y.v_i - jnp.cross(omega_i, y.r_i)
    # What the vehicle's loads and laws use (height, the local axes, the air data) comes
    # without the Earth's rotation angle (`Environment.local_level`); the ECEF quantities are
    # for outputs, and XLA drops them from the solver's loop, where nothing reads them.
    lat, h, c_ni = env.local_level(t, y.r_i)
    r_e = c_ei @ y.r_i
    _, lon, _, c_ne = env.shape.geodetic_ned(r_e)
    atm = env.atmosphere(h)
    wind_n = env.wind.velocity_ned(h, t)
    v_air_b = c_ib.T @ (v_rel_i - c_ni.T @ wind_n)
    w_air_b = y.w_b - c_ib.T @ omega_i
    return Conditions(
        r_e=r_e,
        v_e=c_ei @ v_rel_i,
        v_rel_i=v_rel_i,
        latitude=lat,
        longitude=lon,
        altitude=h,
        dcm_ne=c_ne,
        dcm_ni=c_ni,
        dcm_ei=c_ei,
        dcm_ib=c_ib,
        atmosphere=atm,
        wind_n=wind_n,
        air=air_data(v_air_b, atm.density, atm.speed_of_sound, w_air_b, y.w_b),
        gravity_i=env.gravity.acceleration(y.r_i),
        omega_i=omega_i,
    )


def evaluate(
    t: Float[Array, ""],
    y: FlightState,
    vehicle: AbstractVehicle,
    env: Environment,
    phase: Int[ArrayLike, ""] = 0,
) -> tuple[FlightState, Diagnostics]:
    """The state derivative dy/dt at (t, y) in `phase`, and the diagnostics on the way.

    While the vehicle is held (on the pad) it moves rigidly with the Earth:
    v_i' = omega_E x (omega_E x r_i) and w_b' = 0 (its mass still flows).
    """
    phase = jnp.asarray(phase)
    cond = conditions(t, y, env)
    cg_b = vehicle.cg(y.m, phase)
    loads = vehicle.loads(t, y, cond, cg_b, phase)
    inertia = vehicle.inertia(y.m, phase)
    inertia_rate = vehicle.inertia_rate(y.m, loads.m_dot, phase)
    held = vehicle.held(phase)

    omega_i = env.omega_i()
    a_free = cond.dcm_ib @ loads.force_b / y.m + cond.gravity_i
    a_held = jnp.cross(omega_i, jnp.cross(omega_i, y.r_i))
    h_b = inertia @ y.w_b
    w_dot = solve3(inertia, loads.moment_b - jnp.cross(y.w_b, h_b) - inertia_rate @ y.w_b)
    dy = FlightState(
        r_i=y.v_i,
        v_i=jnp.where(held, a_held, a_free),
        q_ib=quat.quat_derivative(y.q_ib, y.w_b, QUATERNION_GAIN),
        w_b=jnp.where(held, 0.0, w_dot),
        m=loads.m_dot,
        extra=loads.extra_dot,
    )
    fields = {f: getattr(cond, f) for f in Conditions.__dataclass_fields__}
    diag = Diagnostics(**fields, cg_b=cg_b, inertia_b=inertia, loads=loads, phase=phase, held=held)
    return dy, diag


class DiagnosticsView:
    """The `Diagnostics` at (t, y), each level computed on first use: what events (and a
    vehicle's `initial_phase`) see.

    An event condition usually needs a small part of the diagnostics (the altitude, the
    mass, the pressure). Reading `dcm_ei`/`omega_i`/`dcm_ib` computes only the Earth's
    rotation and the attitude; `altitude`/`latitude`/`longitude`/`r_e` only the geodetic
    position; any other `Conditions` field the environment (`conditions`); only
    the vehicle's fields (`loads`, `cg_b`, `inertia_b`, `phase`, `held`) the full
    `evaluate` (`phase` is known without it). What is never read is never traced, which
    keeps compile time (the conditions, traced once per solve, run at its start, in the step
    loop and in the root find) and run time down.
    """

    _FRAMES = ("dcm_ei", "omega_i", "dcm_ib")
    _GEODETIC = ("r_e", "latitude", "longitude", "altitude")

    def __init__(self, t, y: FlightState, vehicle, env: Environment, phase):
        self._args = (t, y, vehicle, env, phase)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        t, y, vehicle, env, phase = self._args
        if name == "phase":
            return jnp.asarray(phase)
        if name in self._FRAMES:
            values = dict(zip(self._FRAMES, _frames(t, y, env)))
        elif name in self._GEODETIC:
            r_e = env.dcm_ei(t) @ y.r_i
            lat, h, _ = env.local_level(t, y.r_i)
            values = dict(r_e=r_e, latitude=lat, longitude=env.shape.geodetic(r_e)[1], altitude=h)
        elif name in Conditions.__dataclass_fields__:
            cond = conditions(t, y, env)
            values = {f: getattr(cond, f) for f in Conditions.__dataclass_fields__}
        elif name in Diagnostics.__dataclass_fields__:
            diag = evaluate(t, y, vehicle, env, phase)[1]
            values = {f: getattr(diag, f) for f in Diagnostics.__dataclass_fields__}
        else:
            raise AttributeError(f"Diagnostics has no field {name!r}")
        for key, value in values.items():
            if key not in self.__dict__:
                self.__dict__[key] = value
        return self.__dict__[name]


def vector_field(t, y: FlightState, args) -> FlightState:
    """diffrax vector field: args = (vehicle, env, phase, ...)."""
    vehicle, env, phase = args[0], args[1], args[2]
    return evaluate(t, y, vehicle, env, phase)[0]


def diagnostics(ts, ys: FlightState, vehicle, env, phases=None) -> Diagnostics:
    """Diagnostics at saved times ts (n,), states ys (leading axis n) and phases (n,)."""
    phases = jnp.zeros(ts.shape, dtype=int) if phases is None else phases
    return jax.vmap(lambda t, y, p: evaluate(t, y, vehicle, env, p)[1])(ts, ys, phases)
