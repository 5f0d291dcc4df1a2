"""Wind models: the velocity of the air relative to the Earth's surface.

Convention: a wind vector is the velocity [m/s] *with which the air moves* (the direction it
blows TO), relative to the rotating Earth, expressed in local North-East-Down (NED) axes at
the point of interest. Winds given in the seed's geographic Up-East-North (UEN, EG) axes are
converted once, at construction (`ConstantWind.from_uen`, `WindProfile.from_uen`,
`LinearShearWind.from_uen`; ``[v_U, v_E, v_N] = [-v_D, v_E, v_N]``, `frames.ned_from_uen`), and
`AbstractWind.velocity_uen` gives any model's wind in UEN axes. A wind of +10 m/s East is air
moving eastward, i.e. a "west wind" in meteorological terms. Meteorological reports give
instead the direction the wind blows FROM, in degrees clockwise from true north (270 deg =
from the west); use
`WindProfile.from_speed_direction` to convert, where::

    v_N = -V cos(psi_from),   v_E = -V sin(psi_from),   v_D = 0

The air-relative velocity used by the aerodynamics is then (DESIGN.md section 4)
``v_air_i = v_i - omega_E x r_i - wind_i``, with ``wind_e = C_en wind_n`` from
`AbstractWind.velocity_ecef` and C_en = C_ne^T the NED -> ECEF direction cosine matrix.

Models are functions of geometric altitude h [m] above the WGS 84 ellipsoid and time t [s];
the models here do not depend on t (it is in the signature for gust/time-varying models).
Parameters are PyTree leaves, so winds can be dispersed under `jax.vmap` and differentiated
with `jax.grad`; h and t broadcast against each other and the result has shape
``broadcast(h, t).shape + (3,)``.
"""

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from launchjax import frames
from launchjax.constants import DEG
from launchjax.numerics import (
    check_finite,
    check_nonnegative,
    check_shape,
    interp1d,
    is_concrete,
    require_x64,
)

__all__ = [
    "AbstractWind",
    "NoWind",
    "ConstantWind",
    "WindProfile",
    "LinearShearWind",
    "DirectionalWindProfile",
]


def _query_shape(h, t) -> tuple[int, ...]:
    return jnp.broadcast_shapes(np.shape(h), np.shape(t))


def _check_vector3(name: str, x) -> None:
    if np.ndim(x) != 1:
        raise ValueError(f"{name} must have shape (3,), got shape {np.shape(x)}")
    check_shape(name, jnp.asarray(x), (3,))
    check_finite(name, x)


class AbstractWind(eqx.Module):
    """A wind field: air velocity relative to the Earth's surface, in local NED axes."""

    @abc.abstractmethod
    def velocity_ned(
        self, h: Float[ArrayLike, "..."], t: Float[ArrayLike, "..."] = 0.0
    ) -> Float[Array, "... 3"]:
        """Wind velocity [m/s] in local NED axes (direction the air moves TO).

        Args:
            h: geometric altitude above the ellipsoid [m].
            t: time [s].

        Returns:
            [v_N, v_E, v_D], shape broadcast(h, t).shape + (3,).
        """

    def velocity_uen(
        self, h: Float[ArrayLike, "..."], t: Float[ArrayLike, "..."] = 0.0
    ) -> Float[Array, "... 3"]:
        """Wind velocity [m/s] in local Up-East-North axes: [v_U, v_E, v_N] = [-v_D, v_E, v_N]."""
        return frames.uen_from_ned(self.velocity_ned(h, t))

    def velocity_ecef(
        self,
        lat: Float[ArrayLike, "..."],
        lon: Float[ArrayLike, "..."],
        h: Float[ArrayLike, "..."],
        t: Float[ArrayLike, "..."] = 0.0,
    ) -> Float[Array, "... 3"]:
        """Wind velocity [m/s] in ECEF axes: wind_e = C_en wind_n, C_en = C_ne^T (`frames.dcm_en`).

        Args:
            lat: geodetic latitude [rad].
            lon: longitude [rad], east positive.
            h: geometric altitude above the ellipsoid [m].
            t: time [s].

        Returns:
            Wind in ECEF axes, shape broadcast(lat, lon, h, t).shape + (3,).
        """
        c_en = frames.dcm_en(lat, lon)
        v_n = self.velocity_ned(h, t)
        return jnp.matmul(c_en, v_n[..., None])[..., 0]


class NoWind(AbstractWind):
    """Still air: exactly zero wind everywhere (with zero, finite gradients)."""

    def velocity_ned(self, h, t=0.0):
        return jnp.zeros(_query_shape(h, t) + (3,), dtype=float)


class ConstantWind(AbstractWind):
    """The same NED wind at every altitude and time.

    Args:
        v_ned: [v_N, v_E, v_D] [m/s], shape (3,), direction the air moves TO.
    """

    v_ned: Float[Array, "3"]

    def __init__(self, v_ned: Float[ArrayLike, "3"]):
        require_x64()
        _check_vector3("v_ned", v_ned)
        self.v_ned = jnp.asarray(v_ned, dtype=float)

    @classmethod
    def from_uen(cls, v_uen: Float[ArrayLike, "3"]) -> "ConstantWind":
        """The wind given as [v_U, v_E, v_N] [m/s] (Up-East-North axes), shape (3,)."""
        _check_vector3("v_uen", v_uen)
        return cls(frames.ned_from_uen(v_uen))

    def velocity_ned(self, h, t=0.0):
        return jnp.broadcast_to(self.v_ned, _query_shape(h, t) + (3,))


class WindProfile(AbstractWind):
    """Tabulated NED wind over altitude, linearly interpolated and clamped at the ends.

    Below ``altitudes[0]`` the wind is ``v_ned[0]``, above ``altitudes[-1]`` it is
    ``v_ned[-1]`` (`numerics.interp1d`).

    Args:
        altitudes: strictly increasing geometric altitudes [m], shape (n,), n >= 2.
        v_ned: wind [v_N, v_E, v_D] [m/s] at each altitude, shape (n, 3).
        smoothing: width [m] of the C1 quadratic blend at interior knots (0: exactly
            piecewise linear); must be below half the smallest knot spacing. Static.
    """

    altitudes: Float[Array, " n"]
    v_ned: Float[Array, "n 3"]
    smoothing: float = eqx.field(static=True)

    def __init__(
        self,
        altitudes: Float[ArrayLike, " n"],
        v_ned: Float[ArrayLike, "n 3"],
        smoothing: float = 0.0,
    ):
        require_x64()
        if np.ndim(altitudes) != 1 or np.shape(altitudes)[0] < 2:
            raise ValueError(
                f"altitudes must be 1-D with at least 2 knots, got shape {np.shape(altitudes)}"
            )
        n = np.shape(altitudes)[0]
        if np.shape(v_ned) != (n, 3):
            raise ValueError(f"v_ned must have shape ({n}, 3), got shape {np.shape(v_ned)}")
        check_finite("altitudes", altitudes)
        check_finite("v_ned", v_ned)
        if is_concrete(altitudes):
            alt = np.asarray(altitudes, dtype=float)
            if not np.all(np.diff(alt) > 0):
                raise ValueError(f"altitudes must be strictly increasing, got {alt!r}")
            if smoothing >= 0.5 * np.min(np.diff(alt)):
                raise ValueError(
                    f"smoothing must be below half the smallest altitude spacing "
                    f"({0.5 * np.min(np.diff(alt))} m), got {smoothing}"
                )
        check_nonnegative("smoothing", smoothing)
        self.altitudes = jnp.asarray(altitudes, dtype=float)
        self.v_ned = jnp.asarray(v_ned, dtype=float)
        self.smoothing = float(smoothing)

    @classmethod
    def from_uen(
        cls,
        altitudes: Float[ArrayLike, " n"],
        v_uen: Float[ArrayLike, "n 3"],
        smoothing: float = 0.0,
    ) -> "WindProfile":
        """The profile given as [v_U, v_E, v_N] [m/s] (Up-East-North axes) at each altitude.

        Args:
            altitudes, smoothing: as in `WindProfile`.
            v_uen: wind at each altitude, shape (n, 3).
        """
        n = np.shape(altitudes)[0] if np.ndim(altitudes) == 1 else None
        if n is None or np.shape(v_uen) != (n, 3):
            raise ValueError(f"v_uen must have shape ({n}, 3), got shape {np.shape(v_uen)}")
        check_finite("v_uen", v_uen)
        return cls(altitudes, frames.ned_from_uen(v_uen), smoothing)

    @classmethod
    def from_speed_direction(
        cls,
        altitudes: Float[ArrayLike, " n"],
        speed: Float[ArrayLike, " n"],
        direction_from_deg: Float[ArrayLike, " n"],
        smoothing: float = 0.0,
    ) -> "WindProfile":
        """Horizontal wind profile from meteorological speed and direction.

        ``v_N = -speed cos(dir)``, ``v_E = -speed sin(dir)``, ``v_D = 0``.

        Args:
            altitudes: strictly increasing geometric altitudes [m], shape (n,).
            speed: horizontal wind speed [m/s], >= 0, shape (n,) or scalar.
            direction_from_deg: direction the wind blows FROM [deg], clockwise from true
                north (0 = from the north, 90 = from the east, 270 = from the west),
                shape (n,) or scalar.
            smoothing: as in `WindProfile`.
        """
        n = np.shape(altitudes)[0] if np.ndim(altitudes) == 1 else None
        for name, v in (("speed", speed), ("direction_from_deg", direction_from_deg)):
            if np.ndim(v) not in (0, 1) or (np.ndim(v) == 1 and np.shape(v)[0] != n):
                raise ValueError(
                    f"{name} must be a scalar or have the shape of altitudes ({n},), "
                    f"got shape {np.shape(v)}"
                )
        check_nonnegative("speed", speed)
        check_finite("direction_from_deg", direction_from_deg)
        psi = jnp.asarray(direction_from_deg, dtype=float) * DEG
        spd = jnp.asarray(speed, dtype=float)
        v_n = -spd * jnp.cos(psi)
        v_e = -spd * jnp.sin(psi)
        shape = np.shape(altitudes)
        v_ned = jnp.stack(
            [
                jnp.broadcast_to(v_n, shape),
                jnp.broadcast_to(v_e, shape),
                jnp.zeros(shape, dtype=float),
            ],
            axis=-1,
        )
        return cls(altitudes, v_ned, smoothing)

    def velocity_ned(self, h, t=0.0):
        h = jnp.asarray(h, dtype=float)
        v = interp1d(h, self.altitudes, self.v_ned, smoothing=self.smoothing)
        return jnp.broadcast_to(v, _query_shape(h, t) + (3,))


class LinearShearWind(AbstractWind):
    """Wind varying linearly with altitude: v(h) = v_ref + shear (h - h_ref), unclamped.

    (The steady linear wind shear of the NASA NESC 6-DOF check cases, NASA/TM-2015-218675.)

    Args:
        v_ned_ref: wind [v_N, v_E, v_D] [m/s] at the reference altitude, shape (3,).
        shear_ned_per_m: d(wind)/dh [(m/s)/m] in NED, shape (3,).
        h_ref: reference geometric altitude [m].
    """

    v_ned_ref: Float[Array, "3"]
    shear_ned_per_m: Float[Array, "3"]
    h_ref: Float[Array, ""]

    def __init__(
        self,
        v_ned_ref: Float[ArrayLike, "3"],
        shear_ned_per_m: Float[ArrayLike, "3"],
        h_ref: Float[ArrayLike, ""] = 0.0,
    ):
        require_x64()
        _check_vector3("v_ned_ref", v_ned_ref)
        _check_vector3("shear_ned_per_m", shear_ned_per_m)
        if np.ndim(h_ref) != 0:
            raise ValueError(f"h_ref must be a scalar, got shape {np.shape(h_ref)}")
        check_finite("h_ref", h_ref)
        self.v_ned_ref = jnp.asarray(v_ned_ref, dtype=float)
        self.shear_ned_per_m = jnp.asarray(shear_ned_per_m, dtype=float)
        self.h_ref = jnp.asarray(h_ref, dtype=float)

    @classmethod
    def from_uen(
        cls,
        v_uen_ref: Float[ArrayLike, "3"],
        shear_uen_per_m: Float[ArrayLike, "3"],
        h_ref: Float[ArrayLike, ""] = 0.0,
    ) -> "LinearShearWind":
        """The shear given in Up-East-North axes: [v_U, v_E, v_N] [m/s] at h_ref and its
        derivative along altitude [(m/s)/m], both shape (3,)."""
        _check_vector3("v_uen_ref", v_uen_ref)
        _check_vector3("shear_uen_per_m", shear_uen_per_m)
        return cls(frames.ned_from_uen(v_uen_ref), frames.ned_from_uen(shear_uen_per_m), h_ref)

    def velocity_ned(self, h, t=0.0):
        dh = jnp.asarray(h, dtype=float) - self.h_ref
        v = self.v_ned_ref + self.shear_ned_per_m * dh[..., None]
        return jnp.broadcast_to(v, _query_shape(h, t) + (3,))


class DirectionalWindProfile(AbstractWind):
    """A horizontal wind-speed profile blowing from one direction, scaled: for dispersions.

    ``speed(h)`` is interpolated in `speed` over `altitudes` (clamped at the ends) and
    multiplied by `scale`; the air moves from `direction_from` (clockwise from true north):
    ``v_N = -scale speed(h) cos(direction_from)``, ``v_E = -scale speed(h) sin(...)``,
    ``v_D = 0``. `scale` and `direction_from` are single leaves, so a Monte Carlo run
    disperses the whole profile's strength and direction with two numbers.

    Args:
        altitudes: strictly increasing geometric altitudes [m], shape (n,), n >= 2.
        speed: wind speed [m/s] >= 0 at each altitude, shape (n,).
        direction_from: direction the wind blows from [rad] (0 north, pi/2 east).
        scale: multiplier of the speed profile [-], >= 0.
    """

    altitudes: Float[Array, " n"]
    speed: Float[Array, " n"]
    direction_from: Float[Array, ""]
    scale: Float[Array, ""]

    def __init__(self, altitudes, speed, direction_from=0.0, scale=1.0):
        require_x64()
        if np.ndim(altitudes) != 1 or np.shape(altitudes)[0] < 2:
            raise ValueError(
                f"altitudes must be 1-D with at least 2 knots, got shape {np.shape(altitudes)}"
            )
        n = np.shape(altitudes)[0]
        if np.shape(speed) != (n,):
            raise ValueError(f"speed must have shape ({n},), got shape {np.shape(speed)}")
        check_finite("altitudes", altitudes)
        check_nonnegative("speed", speed)
        check_finite("direction_from", direction_from)
        check_nonnegative("scale", scale)
        if is_concrete(altitudes) and not np.all(np.diff(np.asarray(altitudes, float)) > 0):
            raise ValueError(f"altitudes must be strictly increasing, got {altitudes!r}")
        self.altitudes = jnp.asarray(altitudes, dtype=float)
        self.speed = jnp.asarray(speed, dtype=float)
        self.direction_from = jnp.asarray(direction_from, dtype=float)
        self.scale = jnp.asarray(scale, dtype=float)

    def velocity_ned(self, h, t=0.0):
        h = jnp.asarray(h, dtype=float)
        s = self.scale * interp1d(h, self.altitudes, self.speed)
        v = jnp.stack(
            [-s * jnp.cos(self.direction_from), -s * jnp.sin(self.direction_from), 0.0 * s],
            axis=-1,
        )
        return jnp.broadcast_to(v, _query_shape(h, t) + (3,))
