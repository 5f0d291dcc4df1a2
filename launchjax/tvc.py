"""Thrust-vector geometry, the gimbal actuator, and open-loop gimbal commands.

Gimbal angles (DESIGN.md section 2): the thrust line is deflected from body x by the cone
angle delta >= 0 in the plane at clock angle kappa, measured from body +y towards body +z:

    u_thrust_b = [cos delta, sin delta cos kappa, sin delta sin kappa]

The equivalent pitch/yaw gimbal pair (what two perpendicular actuators set) is defined by the
thrust line's slopes in the body x-z and x-y planes:

    pitch = atan2(u_z, u_x),  yaw = atan2(u_y, u_x),   u ~ [1, tan(yaw), tan(pitch)]

so both conversions are exact (for |pitch|, |yaw| < 90 deg). The actuator integrates the pair
(nothing is singular at delta = 0, where kappa is undefined). With the gimbal at r_g (body
reference coordinates) and thrust F = T u, the moment about the CG is (r_g - r_cg) x F: for a
gimbal a distance l aft of the CG, M = (0, l T u_z, -l T u_y): positive pitch (u_z > 0)
pushes the tail towards +z and gives a positive (nose-up) pitching moment, positive yaw
(u_y > 0) a negative yawing moment.

Actuator (per axis): first-order lag with time constant tau and rate limit,
x' = clip((lim(cmd) - x) / tau, rate_max), where the command is limited to the cone
|(pitch, yaw)| <= delta_max radially, lim(c) = clip(|c|, delta_max) c / |c|. Both limits are
`numerics.knee_clip`: exact (a linear lag, the command unchanged) up to 0.8 of the limit and
smooth (C2) beyond it, so that the flight can be differentiated and the solver's steps are not
cut at a kink; at the limit itself the output is 0.952 of it.
A `LaunchVehicle` moves its stages' actuators only while they burn, and holds them otherwise
(`launchjax.launch_vehicle`).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from launchjax.numerics import (
    check_finite,
    check_knots,
    check_positive,
    interp1d,
    is_concrete,
    knee_clip,
    safe_atan2,
    safe_norm,
    safe_sqrt,
)

__all__ = [
    "thrust_direction",
    "pitch_yaw_from_delta_kappa",
    "delta_kappa_from_pitch_yaw",
    "thrust_direction_from_pitch_yaw",
    "GimbalActuator",
    "TVCInfo",
    "AbstractGimbalCommand",
    "ZeroGimbal",
    "ConstantGimbal",
    "GimbalSchedule",
]


def thrust_direction(delta: ArrayLike, kappa: ArrayLike) -> Array:
    """Unit thrust direction in body axes from the cone angle delta and clock angle kappa."""
    delta, kappa = jnp.asarray(delta), jnp.asarray(kappa)
    s = jnp.sin(delta)
    return jnp.stack([jnp.cos(delta), s * jnp.cos(kappa), s * jnp.sin(kappa)], axis=-1)


def thrust_direction_from_pitch_yaw(pitch: ArrayLike, yaw: ArrayLike) -> Array:
    """Unit thrust direction in body axes from the pitch/yaw gimbal pair [rad]."""
    v = jnp.stack([jnp.ones_like(jnp.asarray(pitch)), jnp.tan(yaw), jnp.tan(pitch)], axis=-1)
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def pitch_yaw_from_delta_kappa(delta: ArrayLike, kappa: ArrayLike) -> tuple[Array, Array]:
    """(pitch, yaw) gimbal pair [rad] equivalent to (delta, kappa)."""
    u = thrust_direction(delta, kappa)
    return jnp.arctan2(u[..., 2], u[..., 0]), jnp.arctan2(u[..., 1], u[..., 0])


def delta_kappa_from_pitch_yaw(pitch: ArrayLike, yaw: ArrayLike) -> tuple[Array, Array]:
    """(delta, kappa) [rad] equivalent to the (pitch, yaw) pair; kappa = 0 at delta = 0."""
    u = thrust_direction_from_pitch_yaw(pitch, yaw)
    lateral = safe_sqrt(u[..., 1] ** 2 + u[..., 2] ** 2)
    return safe_atan2(lateral, u[..., 0]), safe_atan2(u[..., 2], u[..., 1])


class GimbalActuator(eqx.Module):
    """First-order lag with rate limit and cone limit, acting on the (pitch, yaw) pair.

    Args:
        delta_max: cone-angle limit [rad] (> 0).
        time_constant: lag time constant tau [s] (> 0).
        rate_max: slew-rate limit per axis [rad/s] (> 0).
    """

    delta_max: Float[Array, ""]
    time_constant: Float[Array, ""]
    rate_max: Float[Array, ""]

    def __init__(self, delta_max=0.0873, time_constant=0.05, rate_max=0.35):
        for name, value in (
            ("delta_max", delta_max),
            ("time_constant", time_constant),
            ("rate_max", rate_max),
        ):
            check_positive(name, value)
        if is_concrete(delta_max) and np.any(np.asarray(delta_max) >= 0.5 * np.pi):
            # (pitch, yaw) describes deflections below 90 deg only: u ~ [1, tan yaw, tan pitch].
            raise ValueError(f"delta_max must be below pi/2 rad (90 deg), got {delta_max!r}")
        self.delta_max = jnp.asarray(delta_max, dtype=float)
        self.time_constant = jnp.asarray(time_constant, dtype=float)
        self.rate_max = jnp.asarray(rate_max, dtype=float)

    def limit(self, command: Float[Array, "2"]) -> Array:
        """Radial saturation of a (pitch, yaw) command to the cone delta_max: unchanged up to
        0.8 delta_max, smooth beyond (`numerics.knee_clip`)."""
        size = safe_norm(command)
        safe = jnp.where(size > 0, size, 1.0)
        scale = jnp.where(size > 0, knee_clip(size, self.delta_max) / safe, 1.0)
        return command * scale

    def rate(self, position: Float[Array, "2"], command: Float[Array, "2"]) -> Array:
        """Actuator state derivative [rad/s] towards the limited command: the lag
        (target - x) / tau, limited per axis to rate_max (`numerics.knee_clip`)."""
        error = self.limit(command) - position
        return knee_clip(error / self.time_constant, self.rate_max)


class TVCInfo(eqx.Module):
    """What a control law may know of the thrust-vector control at the current state."""

    thrust: Float[Array, ""]  # thrust magnitude [N]
    lever_b: Float[Array, "3"]  # gimbal point minus CG, body axes [m]
    inertia_b: Float[Array, "3 3"]  # inertia about the CG [kg m^2]
    delta_max: Float[Array, ""]  # gimbal cone limit [rad]


class AbstractGimbalCommand(eqx.Module):
    """Gimbal (pitch, yaw) command [rad] and roll moment [N m] as a function of the flight."""

    @abc.abstractmethod
    def __call__(self, t, state, cond, info: TVCInfo) -> tuple[Array, Array]:
        """((pitch, yaw) command [rad], roll moment about body x [N m]) at time t [s],
        `state` (FlightState), environment `cond` (Conditions) and TVC data `info`."""

    def jump_times(self) -> Array:
        """Times [s] at which the command has kinks or steps (declared to the solver)."""
        return jnp.zeros(0)


class ZeroGimbal(AbstractGimbalCommand):
    """Gimbal held at zero, no roll moment."""

    def __call__(self, t, state, cond, info):
        return jnp.zeros(2), jnp.zeros(())


class ConstantGimbal(AbstractGimbalCommand):
    """A constant gimbal command (delta, kappa) [rad] and roll moment [N m]."""

    delta: Float[Array, ""]
    kappa: Float[Array, ""]
    roll_moment: Float[Array, ""]

    def __init__(self, delta=0.0, kappa=0.0, roll_moment=0.0):
        for name, value in (("delta", delta), ("kappa", kappa), ("roll_moment", roll_moment)):
            check_finite(name, value)
        self.delta = jnp.asarray(delta, dtype=float)
        self.kappa = jnp.asarray(kappa, dtype=float)
        self.roll_moment = jnp.asarray(roll_moment, dtype=float)

    def __call__(self, t, state, cond, info):
        return jnp.stack(pitch_yaw_from_delta_kappa(self.delta, self.kappa)), self.roll_moment


class GimbalSchedule(AbstractGimbalCommand):
    """Tabulated (pitch, yaw) gimbal commands [rad] over time, linear, clamped at the ends."""

    times: Float[Array, " n"]
    pitch: Float[Array, " n"]
    yaw: Float[Array, " n"]

    def __init__(self, times, pitch, yaw):
        times = jnp.asarray(times, dtype=float)
        pitch, yaw = jnp.asarray(pitch, dtype=float), jnp.asarray(yaw, dtype=float)
        for name, value in (("pitch", pitch), ("yaw", yaw)):
            check_knots("times", times, value, name)
        self.times, self.pitch, self.yaw = times, pitch, yaw

    def __call__(self, t, state, cond, info):
        command = jnp.stack(
            [interp1d(t, self.times, self.pitch), interp1d(t, self.times, self.yaw)]
        )
        return command, jnp.zeros(())

    def jump_times(self):
        return self.times
