"""Initial conditions from what users have: geodetic position, NED velocity, Euler angles.

r_e   = geodetic_to_ecef(lat, lon, h)                     (the environment's Earth shape)
v_e   = C_en v_ned                                        Earth-relative velocity
r_i   = C_ie(t0) r_e,   v_i = C_ie(t0) (v_e + omega_E x r_e)
C_nb  = from 3-2-1 Euler angles (yaw psi, pitch theta, roll phi) of the body w.r.t. NED
q_ib  = quat(C_ie C_en C_nb)
w_b   = given inertial rate, or (rate relative to the Earth) + C_bi omega_E
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import ArrayLike

from launchjax import quaternion as quat
from launchjax.dynamics import FlightState
from launchjax.environment import Environment
from launchjax.numerics import check_finite, check_in_range, check_option, check_positive

__all__ = ["initial_state"]


def initial_state(
    env: Environment,
    *,
    latitude: ArrayLike,
    longitude: ArrayLike,
    altitude: ArrayLike,
    mass: ArrayLike,
    velocity_ned: ArrayLike = (0.0, 0.0, 0.0),
    euler_ned: ArrayLike = (0.0, 0.0, 0.0),
    body_rates: ArrayLike = (0.0, 0.0, 0.0),
    rates_relative_to: str = "inertial",
    t0: float = 0.0,
    extra=None,
) -> FlightState:
    """A `FlightState` at time t0 [s] from geodetic and local-frame quantities.

    Args:
        env: the environment (Earth shape, rotation rate and angle).
        latitude, longitude: geodetic [rad]; altitude: geodetic height [m].
        mass: total mass [kg].
        velocity_ned: Earth-relative velocity in local North-East-Down [m/s].
        euler_ned: (yaw psi, pitch theta, roll phi) [rad], 3-2-1, body w.r.t. NED.
        body_rates: (p, q, r) [rad/s] in body axes, relative to inertial space or to the
            Earth according to `rates_relative_to` ("inertial" or "earth").
        t0: initial time [s] (sets the Earth rotation angle).
        extra: initial vehicle extra states (default: none, an empty array).
    """
    check_option("rates_relative_to", rates_relative_to, {"inertial", "earth"})
    check_in_range("latitude", latitude, -jnp.pi / 2, jnp.pi / 2)
    for name, value in (
        ("longitude", longitude),
        ("altitude", altitude),
        ("velocity_ned", velocity_ned),
        ("euler_ned", euler_ned),
        ("body_rates", body_rates),
    ):
        check_finite(name, value)
    check_positive("mass", mass)
    values = (latitude, longitude, altitude, mass, velocity_ned, euler_ned, body_rates, t0)
    values = tuple(jnp.asarray(x, dtype=float) for x in values)
    extra = jnp.zeros(0) if extra is None else extra
    return _initial_state(env, *values, extra, earth_rates=rates_relative_to == "earth")


@eqx.filter_jit
def _initial_state(
    env, lat, lon, h, mass, velocity_ned, euler_ned, body_rates, t0, extra, *, earth_rates
):
    """`initial_state` from validated arrays, as one compiled program: built eagerly, its ~25
    small operations were as many programs to lower and compile (or load from the cache)."""
    r_e = env.shape.ecef(lat, lon, h)
    c_ne = env.shape.dcm_ne(lat, lon)
    c_ie = env.dcm_ei(t0).T
    omega_i = env.omega_i()
    v_e = c_ne.T @ velocity_ned
    r_i = c_ie @ r_e
    v_i = c_ie @ v_e + jnp.cross(omega_i, r_i)
    psi, theta, phi = euler_ned
    c_nb = quat.dcm_from_quat(quat.quat_from_euler321(psi, theta, phi))
    c_ib = c_ie @ c_ne.T @ c_nb
    q_ib = quat.quat_from_dcm(c_ib)
    w_b = body_rates + c_ib.T @ omega_i if earth_rates else body_rates
    return FlightState(r_i=r_i, v_i=v_i, q_ib=q_ib, w_b=w_b, m=mass, extra=extra)
