"""Launch site: where the vehicle stands and where it is aimed.

The vehicle stands vertically (body x along the local geodetic up), at rest relative to the
Earth, with its pitch plane towards the launch azimuth A: as 3-2-1 Euler angles w.r.t. NED,
(yaw, pitch, roll) = (A, 90 deg, 0). Pitching nose-down (negative body-y rotation) from there
tilts the nose towards A; body +z points towards A (downrange), body +y to the right of A.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from launchjax.dynamics import FlightState
from launchjax.environment import Environment
from launchjax.events import AltitudeCrossing
from launchjax.initial import initial_state
from launchjax.numerics import check_finite, check_in_range, check_nonnegative
from launchjax.vehicle import AbstractVehicle

__all__ = ["LaunchSite"]


class LaunchSite(eqx.Module):
    """Geodetic latitude/longitude [rad], height [m], launch azimuth [rad], tower height [m]."""

    latitude: Float[Array, ""]
    longitude: Float[Array, ""]
    altitude: Float[Array, ""]
    azimuth: Float[Array, ""]
    tower_height: Float[Array, ""]

    def __init__(
        self, latitude=0.0, longitude=0.0, altitude=0.0, azimuth=jnp.pi / 2, tower_height=60.0
    ):
        check_in_range("latitude", latitude, -jnp.pi / 2, jnp.pi / 2)
        for name, value in (("longitude", longitude), ("altitude", altitude), ("azimuth", azimuth)):
            check_finite(name, value)
        check_nonnegative("tower_height", tower_height)
        self.latitude = jnp.asarray(latitude, dtype=float)
        self.longitude = jnp.asarray(longitude, dtype=float)
        self.altitude = jnp.asarray(altitude, dtype=float)
        self.azimuth = jnp.asarray(azimuth, dtype=float)
        self.tower_height = jnp.asarray(tower_height, dtype=float)

    def initial_state(self, env: Environment, vehicle: AbstractVehicle, t0=0.0) -> FlightState:
        """The vehicle on the pad at t0: vertical, aimed at the azimuth, at rest on the Earth."""
        return initial_state(
            env,
            latitude=self.latitude,
            longitude=self.longitude,
            altitude=self.altitude,
            mass=vehicle.mass0(),
            euler_ned=jnp.stack([self.azimuth, jnp.pi / 2, 0.0]),
            rates_relative_to="earth",
            t0=t0,
            extra=vehicle.initial_extra(),
        )

    def plane_normal_i(self, env: Environment, t0=0.0) -> Float[Array, "3"]:
        """Unit normal of the launch plane in ECI at t0: up x (azimuth direction)."""
        return _plane_normal_i(self, env, jnp.asarray(t0, dtype=float))

    def tower_clear(self) -> AltitudeCrossing:
        """Event: the vehicle's CG climbs through the top of the tower."""
        return AltitudeCrossing(self.altitude + self.tower_height, name="tower_clear")


@eqx.filter_jit  # one program, not one per operation when called eagerly (scenario loading)
def _plane_normal_i(site: LaunchSite, env: Environment, t0) -> Float[Array, "3"]:
    c_ne = env.shape.dcm_ne(site.latitude, site.longitude)
    c_ie = env.dcm_ei(t0).T
    north, east, down = c_ne[0], c_ne[1], c_ne[2]
    ahead = jnp.cos(site.azimuth) * north + jnp.sin(site.azimuth) * east
    return c_ie @ jnp.cross(-down, ahead)
