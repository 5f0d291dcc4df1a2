"""Attitude control through thrust-vector control: a PD law on the quaternion error.

With q the vehicle's attitude and q_c the guidance's, the error e (body axes) is twice the
vector part of q_c* (x) q, 2 sin(theta / 2) n for the shortest rotation by theta about n (the
rotation vector to first order; `quat_error`, computed from the two attitude matrices by
`quaternion.dcm_error`), and the rate error is w_b - w_ref, w_ref = C_bi omega_E
(the rate of a frame fixed to the rotating Earth, so that the vehicle on the pad has none).
The commanded moment is inertia-scaled, so the gains read as a natural frequency and damping:

    M_cmd = -J (omega_n^2 e + 2 zeta omega_n (w_b - w_ref))

with omega_n [rad/s] and zeta [-] scheduled over time or dynamic pressure (linear tables;
separate pitch/yaw and roll channels). Pitch and yaw are allocated to the gimbal through the
TVC geometry (`tvc`): with lever r = r_gimbal - r_cg = (-l, 0, 0) and thrust T,
M = (0, l T u_z, -l T u_y), so u_z = M_y / (l T), u_y = -M_z / (l T), exactly while
|(u_y, u_z)| <= sin(delta_max) (the authority), limited smoothly beyond. The gimbal actuator
then delivers the command unchanged up to 0.8 delta_max (`tvc.GimbalActuator`: its cone
limit is smooth from there to delta_max) after its lag; the roll channel
commands the roll moment directly (seed 001's spin moment).

Structure (which variable schedules the gains) is static; all numbers are PyTree leaves.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from launchjax import quaternion as quat
from launchjax.guidance import AbstractGuidance
from launchjax.numerics import (
    check_finite,
    check_knots,
    check_option,
    check_positive,
    interp1d,
    knee_clip,
    safe_norm,
)
from launchjax.tvc import AbstractGimbalCommand

__all__ = ["Schedule", "AttitudeController"]


class Schedule(eqx.Module):
    """A gain schedule: values at knots of time [s] or dynamic pressure [Pa], linear, clamped."""

    knots: Float[Array, " n"]
    values: Float[Array, " n"]
    variable: str = eqx.field(static=True)

    def __init__(self, knots=(0.0, 1.0), values=(1.0, 1.0), variable: str = "time"):
        check_option("variable", variable, {"time", "qbar"})
        knots = jnp.asarray(knots, dtype=float)
        values = jnp.asarray(values, dtype=float)
        check_knots("knots", knots, values)
        check_positive("values", values)
        self.knots, self.values, self.variable = knots, values, variable

    @classmethod
    def constant(cls, value: float) -> Schedule:
        return cls((0.0, 1.0), (value, value))

    def __call__(self, t, cond) -> Array:
        x = t if self.variable == "time" else cond.air.qbar
        return interp1d(x, self.knots, self.values)

    def jump_times(self) -> Array:
        return self.knots if self.variable == "time" else jnp.zeros(0)


class AttitudeController(AbstractGimbalCommand):
    """PD attitude control of a guidance law's attitude through the gimbal (see the module).

    Args:
        guidance: the commanded attitude.
        omega_n, zeta: pitch/yaw natural frequency [rad/s] and damping [-] schedules.
        omega_n_roll, zeta_roll: the roll channel's.
        omega_e: Earth rotation rate [rad/s] (for the reference rate).
    """

    guidance: AbstractGuidance
    omega_n: Schedule
    zeta: Schedule
    omega_n_roll: Schedule
    zeta_roll: Schedule
    omega_e: Float[Array, ""]

    def __init__(
        self,
        guidance,
        omega_n=None,
        zeta=None,
        omega_n_roll=None,
        zeta_roll=None,
        omega_e=7.292115e-5,
    ):
        if not isinstance(guidance, AbstractGuidance):
            raise ValueError(f"guidance must be an AbstractGuidance, got {guidance!r}")
        for name, value in (
            ("omega_n", omega_n),
            ("zeta", zeta),
            ("omega_n_roll", omega_n_roll),
            ("zeta_roll", zeta_roll),
        ):
            if value is not None and not isinstance(value, Schedule):
                raise ValueError(f"{name} must be a Schedule (or None), got {value!r}")
        check_finite("omega_e", omega_e)
        self.guidance = guidance
        self.omega_n = Schedule.constant(2.0) if omega_n is None else omega_n
        self.zeta = Schedule.constant(0.7) if zeta is None else zeta
        self.omega_n_roll = Schedule.constant(1.0) if omega_n_roll is None else omega_n_roll
        self.zeta_roll = Schedule.constant(0.7) if zeta_roll is None else zeta_roll
        self.omega_e = jnp.asarray(omega_e, dtype=float)

    def attitude_error(self, t, state, cond) -> Float[Array, "3"]:
        """Attitude error e = 2 sin(theta / 2) n [rad], body axes, of the rotation (angle
        theta about n) from the commanded to the actual attitude: the rotation vector theta n
        to first order (0.90 of it at 90 deg; `quaternion.dcm_error`)."""
        return quat.dcm_error(self.guidance.dcm(t, state, cond), cond.dcm_ib)

    def moment(self, t, state, cond, inertia_b) -> Float[Array, "3"]:
        """Commanded moment about the CG [N m], body axes."""
        e = self.attitude_error(t, state, cond)
        w_ref = cond.dcm_ib.T @ jnp.stack([0.0, 0.0, self.omega_e])
        de = state.w_b - w_ref
        wn, z = self.omega_n(t, cond), self.zeta(t, cond)
        wr, zr = self.omega_n_roll(t, cond), self.zeta_roll(t, cond)
        wn2 = jnp.stack([wr**2, wn**2, wn**2])
        damp = jnp.stack([2 * zr * wr, 2 * z * wn, 2 * z * wn])
        return -inertia_b @ (wn2 * e + damp * de)

    def __call__(self, t, state, cond, info):
        m = self.moment(t, state, cond, info.inertia_b)
        arm = jnp.maximum(-info.lever_b[0], 1e-3)
        authority = jnp.maximum(info.thrust, 1.0) * arm
        lateral = jnp.stack([-m[2], m[1]]) / authority  # (u_y, u_z) wanted
        size = safe_norm(lateral)
        # Exact within the authority |u_lateral| <= sin(delta_max); beyond it limited
        # smoothly to sin(2 delta_max) (the actuator limits the cone to delta_max).
        knee = jnp.sin(jnp.minimum(info.delta_max, 0.7))
        limit = jnp.sin(jnp.minimum(2.0 * info.delta_max, 1.4))
        safe = jnp.where(size > 0, size, 1.0)
        lateral = lateral * jnp.where(size > 0, knee_clip(size, limit, knee / limit) / safe, 1.0)
        u_x = jnp.sqrt(1.0 - jnp.sum(lateral**2))
        gimbal = jnp.stack([jnp.arctan2(lateral[1], u_x), jnp.arctan2(lateral[0], u_x)])
        # Without thrust the gimbal has no authority: centre it.
        return jnp.where(info.thrust > 0, gimbal, 0.0), m[0]

    def jump_times(self):
        return jnp.concatenate(
            [
                self.guidance.jump_times(),
                self.omega_n.jump_times(),
                self.zeta.jump_times(),
                self.omega_n_roll.jump_times(),
                self.zeta_roll.jump_times(),
            ]
        )
