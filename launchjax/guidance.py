"""Guidance: the commanded attitude of the vehicle over the flight.

A guidance law gives the commanded direction of the body x axis (the thrust axis) d_i in ECI;
the commanded attitude is completed with the roll reference "body y to the right of the
flight plane": y_b = unit(-p - (-p . d) d), z_b = x_b x y_b, where p is the unit normal of the
launch plane, p = up_0 x h_0 (up and azimuth direction at the launch site, fixed in inertial
space at t0), so that on the pad the commanded attitude is the launch-site attitude
(`launch_site`: yaw = azimuth, pitch = 90 deg, roll = 0).

Laws (all values are PyTree leaves, so they can be tuned by gradient):

    `GravityTurn`     vertical rise along the local up; from t_kick, a pitch-over of
                      `kick_angle` towards the azimuth over `kick_duration` (linear in angle);
                      then a smooth blend over `blend_duration` to the velocity direction,
                      which it tracks to the end: Earth-relative by default (winds give
                      incidence, not steering), or air-relative (zero angle of attack).
    `PitchProgram`    tabulated pitch (elevation of d above the local horizontal, in the
                      launch plane) over time, linear between knots.
    `LinearTangent`   upper-stage steering tan(theta) = tan(theta_0) + rate (t - t_0): the
                      elevation theta of d above the local horizontal in the launch plane.
    `SequencedGuidance`  one law, then another after a switch time (smoothly blended).

Times where a law has kinks are returned by `jump_times()` and declared to the solver.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from launchjax.numerics import (
    check_finite,
    check_knots,
    check_nonnegative,
    check_positive,
    interp1d,
    safe_normalize,
)

__all__ = [
    "AbstractGuidance",
    "GravityTurn",
    "PitchProgram",
    "LinearTangent",
    "SequencedGuidance",
    "commanded_dcm",
    "local_axes_i",
]


def local_axes_i(cond) -> tuple[Array, Array]:
    """(geodetic up, north) unit vectors in ECI at the vehicle."""
    c_in = cond.dcm_ni.T
    return -c_in[:, 2], c_in[:, 0]


def commanded_dcm(d_i: Float[Array, "3"], plane_normal_i: Float[Array, "3"]) -> Array:
    """C_ib of the commanded attitude: body x along d_i, body y = unit(-p, orthogonal to d)."""
    x = safe_normalize(d_i)
    y = safe_normalize(-plane_normal_i + (plane_normal_i @ x) * x)
    z = jnp.cross(x, y)
    return jnp.stack([x, y, z], axis=1)


def _smoothstep(s):
    s = jnp.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


class AbstractGuidance(eqx.Module):
    """Commanded thrust-axis direction d_i(t, state, cond) in ECI."""

    plane_normal_i: eqx.AbstractVar[Float[Array, "3"]]

    @abc.abstractmethod
    def direction(self, t, state, cond) -> Float[Array, "3"]:
        """Unit commanded direction of body x, ECI."""

    def dcm(self, t, state, cond) -> Float[Array, "3 3"]:
        """The commanded attitude C_ib."""
        return commanded_dcm(self.direction(t, state, cond), self.plane_normal_i)

    def jump_times(self) -> Array:
        return jnp.zeros(0)

    def _in_plane(self, cond, elevation):
        """Direction at `elevation` above the local horizontal, towards the azimuth."""
        up, _ = local_axes_i(cond)
        ahead = safe_normalize(jnp.cross(self.plane_normal_i, up))
        return jnp.cos(elevation) * ahead + jnp.sin(elevation) * up


class GravityTurn(AbstractGuidance):
    """Vertical rise, pitch-over, blend, then zero-alpha gravity turn (see the module).

    Args:
        plane_normal_i: launch-plane normal, ECI (`LaunchSite.plane_normal_i`).
        kick_time: start of the pitch-over [s]; kick_angle: its size [rad];
        kick_duration: its length [s]; blend_duration: blend to the velocity direction [s].
        reference: the velocity the turn follows after the blend: "earth" (relative to the
            rotating Earth: winds do not steer the trajectory, they give incidence that the
            attitude controller holds against) or "air" (air-relative: zero incidence, so a
            wind turns the trajectory -- at low speed a tail wind larger than the horizontal
            ground speed turns it round). Static.
        in_plane: follow the velocity's projection on the launch plane (default): the turn
            steers in pitch only and holds the azimuth, as a first-stage attitude program
            does; out-of-plane velocity (from a crosswind, CG offset or misalignment during
            the slow vertical rise, where a metre per second is a large heading change)
            becomes sideslip instead of a heading change. False follows the full 3-D
            velocity. Static.
    """

    plane_normal_i: Float[Array, "3"]
    kick_time: Float[Array, ""]
    kick_angle: Float[Array, ""]
    kick_duration: Float[Array, ""]
    blend_duration: Float[Array, ""]
    reference: str = eqx.field(static=True)
    in_plane: bool = eqx.field(static=True)

    def __init__(
        self,
        plane_normal_i,
        kick_time=10.0,
        kick_angle=0.05,
        kick_duration=10.0,
        blend_duration=10.0,
        reference="earth",
        in_plane=True,
    ):
        self.in_plane = bool(in_plane)
        if reference not in ("earth", "air"):
            raise ValueError(f"reference must be 'earth' or 'air', got {reference!r}")
        self.reference = reference
        check_finite("plane_normal_i", plane_normal_i)
        check_nonnegative("kick_time", kick_time)
        check_finite("kick_angle", kick_angle)
        check_positive("kick_duration", kick_duration)
        check_positive("blend_duration", blend_duration)
        self.plane_normal_i = jnp.asarray(plane_normal_i, dtype=float)
        self.kick_time = jnp.asarray(kick_time, dtype=float)
        self.kick_angle = jnp.asarray(kick_angle, dtype=float)
        self.kick_duration = jnp.asarray(kick_duration, dtype=float)
        self.blend_duration = jnp.asarray(blend_duration, dtype=float)

    def direction(self, t, state, cond):
        s = jnp.clip((t - self.kick_time) / self.kick_duration, 0.0, 1.0)
        w = _smoothstep((t - self.kick_time - self.kick_duration) / self.blend_duration)
        # After the blend (w = 1, most of the ascent) the kick's direction has weight 0: it is
        # not computed (its sine and cosine, the local axes: the Falcon 9 vector field took
        # 0.50 against 0.64 us per evaluation, 2-core VM, 2026-12-18). The same value and
        # derivative either way; under vmap the branches become a select.
        kick = jax.lax.cond(
            w < 1.0,
            lambda: self._in_plane(cond, jnp.pi / 2 - self.kick_angle * s),
            lambda: jnp.zeros(3),
        )
        if self.reference == "air":
            v_ref_i = cond.dcm_ib @ cond.air.v_air_b
        else:
            v_ref_i = cond.v_rel_i
        if self.in_plane:
            n = safe_normalize(self.plane_normal_i)
            v_ref_i = v_ref_i - (v_ref_i @ n) * n
        return safe_normalize((1.0 - w) * kick + w * safe_normalize(v_ref_i))

    def jump_times(self):
        t1 = self.kick_time + self.kick_duration
        return jnp.stack([self.kick_time, t1, t1 + self.blend_duration])


class PitchProgram(AbstractGuidance):
    """Tabulated elevation of the thrust axis above the local horizontal [rad] over time."""

    plane_normal_i: Float[Array, "3"]
    times: Float[Array, " n"]
    elevation: Float[Array, " n"]

    def __init__(self, plane_normal_i, times, elevation):
        times = jnp.asarray(times, dtype=float)
        elevation = jnp.asarray(elevation, dtype=float)
        check_knots("times", times, elevation, "elevation")
        check_finite("plane_normal_i", plane_normal_i)
        self.plane_normal_i = jnp.asarray(plane_normal_i, dtype=float)
        self.times, self.elevation = times, elevation

    def direction(self, t, state, cond):
        return self._in_plane(cond, interp1d(t, self.times, self.elevation))

    def jump_times(self):
        return self.times


class LinearTangent(AbstractGuidance):
    """tan(elevation) = tan_theta0 + rate (t - t0), elevation in the launch plane."""

    plane_normal_i: Float[Array, "3"]
    t0: Float[Array, ""]
    tan_theta0: Float[Array, ""]
    rate: Float[Array, ""]

    def __init__(self, plane_normal_i, t0, tan_theta0, rate):
        for name, value in (
            ("plane_normal_i", plane_normal_i),
            ("t0", t0),
            ("tan_theta0", tan_theta0),
            ("rate", rate),
        ):
            check_finite(name, value)
        self.plane_normal_i = jnp.asarray(plane_normal_i, dtype=float)
        self.t0 = jnp.asarray(t0, dtype=float)
        self.tan_theta0 = jnp.asarray(tan_theta0, dtype=float)
        self.rate = jnp.asarray(rate, dtype=float)

    def direction(self, t, state, cond):
        return self._in_plane(cond, jnp.arctan(self.tan_theta0 + self.rate * (t - self.t0)))


class SequencedGuidance(AbstractGuidance):
    """`first` until `switch_time`, then a smooth blend over `blend_duration` to `second`
    (e.g. a gravity turn for the first stage, linear-tangent steering for the upper stage)."""

    first: AbstractGuidance
    second: AbstractGuidance
    switch_time: Float[Array, ""]
    blend_duration: Float[Array, ""]

    def __init__(self, first, second, switch_time, blend_duration=5.0):
        check_finite("switch_time", switch_time)
        check_positive("blend_duration", blend_duration)
        self.first, self.second = first, second
        self.switch_time = jnp.asarray(switch_time, dtype=float)
        self.blend_duration = jnp.asarray(blend_duration, dtype=float)

    @property
    def plane_normal_i(self):
        return self.first.plane_normal_i

    def direction(self, t, state, cond):
        w = _smoothstep((t - self.switch_time) / self.blend_duration)
        a = self.first.direction(t, state, cond)
        b = self.second.direction(t, state, cond)
        return safe_normalize((1.0 - w) * a + w * b)

    def jump_times(self):
        own = jnp.stack([self.switch_time, self.switch_time + self.blend_duration])
        return jnp.concatenate([self.first.jump_times(), self.second.jump_times(), own])
