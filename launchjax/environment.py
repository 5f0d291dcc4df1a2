"""The flight environment: Earth shape and rotation, gravity, atmosphere and wind.

Composition only; the physics lives in `frames`, `gravity`, `atmosphere` and `wind`.

Earth shapes map ECEF positions to the local geodetic coordinates (latitude, longitude,
height) and give the local North-East-Down axes:
    `EllipsoidEarth`  an oblate ellipsoid (WGS 84 by default) or a sphere (f = 0);
    `FlatEarth`       a flat, non-rotating plane tangent to a sphere of radius R at
                      latitude 0, longitude 0: height h = x_e - R, north = z_e, east = y_e,
                      "latitude" z_e/R and "longitude" y_e/R (arc lengths over R). For
                      analytic tests with `UniformGravity`.
The Earth rotates about ECEF/ECI z at `omega` [rad/s]; the rotation angle is
Omega(t) = angle0 + omega t, and C_ei = R3(Omega) maps ECI into ECEF.
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from launchjax import frames
from launchjax.aero import AirData
from launchjax.atmosphere import (
    AbstractAtmosphere,
    AtmosphereState,
    USStandardAtmosphere1976,
    Vacuum,
)
from launchjax.constants import NESC_OMEGA, WGS84_A, WGS84_OMEGA
from launchjax.gravity import (
    AbstractGravity,
    J2Gravity,
    PointMassGravity,
    UniformGravity,
    ZonalGravity,
)
from launchjax.numerics import check_finite, check_positive
from launchjax.wind import AbstractWind, NoWind

__all__ = [
    "Conditions",
    "AbstractEarthShape",
    "EllipsoidEarth",
    "FlatEarth",
    "Environment",
]


class AbstractEarthShape(eqx.Module):
    """Geodetic coordinates of ECEF positions and the local NED axes."""

    axisymmetric: ClassVar[bool] = False
    """Whether the shape is symmetric about the Earth's spin axis (ECEF z). Its latitude and
    height then do not depend on the longitude, so `geodetic_ned` of an ECI position gives the
    latitude, the height and the local axes in ECI (its longitude is the right ascension):
    `Environment.local_level` uses it."""

    @abc.abstractmethod
    def geodetic(self, r_e: Float[Array, "3"]) -> tuple[Array, Array, Array]:
        """(latitude [rad], longitude [rad], height [m]) of an ECEF position [m]."""

    @abc.abstractmethod
    def ecef(self, lat, lon, h) -> Float[Array, "3"]:
        """ECEF position [m] of a geodetic point."""

    @abc.abstractmethod
    def dcm_ne(self, lat, lon) -> Float[Array, "3 3"]:
        """C_ne mapping ECEF-expressed vectors into local North-East-Down."""

    @abc.abstractmethod
    def geodetic_ned(self, r_e: Float[Array, "3"]) -> tuple[Array, Array, Array, Array]:
        """(latitude, longitude, height, C_ne) at an ECEF position: `geodetic` and `dcm_ne`
        there, in one (what the vector field needs at every evaluation)."""

    @abc.abstractmethod
    def surface_distance(self, lat0, lon0, lat, lon) -> Array:
        """Distance [m] over the surface between two geodetic points."""


class EllipsoidEarth(AbstractEarthShape):
    """An ellipsoid of revolution (default WGS 84) or, with f = 0, a sphere."""

    ellipsoid: frames.Ellipsoid = frames.WGS84
    axisymmetric: ClassVar[bool] = True

    @classmethod
    def sphere(cls, radius: float = WGS84_A) -> EllipsoidEarth:
        return cls(frames.Ellipsoid.sphere(radius))

    def geodetic(self, r_e):
        return frames.ecef_to_geodetic(r_e, self.ellipsoid)

    def ecef(self, lat, lon, h):
        return frames.geodetic_to_ecef(lat, lon, h, self.ellipsoid)

    def dcm_ne(self, lat, lon):
        return frames.dcm_ne(lat, lon)

    def geodetic_ned(self, r_e):
        return frames.ecef_to_geodetic_ned(r_e, self.ellipsoid)

    def surface_distance(self, lat0, lon0, lat, lon):
        """Great-circle (haversine) distance on the sphere of radius a: within 0.7 % of the
        ellipsoidal geodesic on WGS 84."""
        hav = (
            jnp.sin((lat - lat0) / 2) ** 2
            + jnp.cos(lat0) * jnp.cos(lat) * jnp.sin((lon - lon0) / 2) ** 2
        )
        return 2.0 * self.ellipsoid.a * jnp.arcsin(jnp.sqrt(jnp.clip(hav, 0.0, 1.0)))


class FlatEarth(AbstractEarthShape):
    """A flat Earth tangent at latitude 0, longitude 0 of a sphere of radius R (see module)."""

    radius: Float[Array, ""]

    def __init__(self, radius: float = WGS84_A):
        check_positive("radius", radius)
        self.radius = jnp.asarray(radius, dtype=float)

    def geodetic(self, r_e):
        return r_e[2] / self.radius, r_e[1] / self.radius, r_e[0] - self.radius

    def ecef(self, lat, lon, h):
        return jnp.stack([self.radius + h, lon * self.radius, lat * self.radius])

    def dcm_ne(self, lat, lon):
        return jnp.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])

    def geodetic_ned(self, r_e):
        lat, lon, h = self.geodetic(r_e)
        return lat, lon, h, self.dcm_ne(lat, lon)

    def surface_distance(self, lat0, lon0, lat, lon):
        """Planar distance (exact on the flat Earth)."""
        return self.radius * jnp.hypot(lat - lat0, lon - lon0)


class Environment(eqx.Module):
    """Earth shape and rotation, gravity, atmosphere and wind.

    Args:
        shape: the Earth's shape (`EllipsoidEarth` or `FlatEarth`).
        omega: Earth rotation rate [rad/s] about z (0 for a non-rotating Earth).
        angle0: Earth rotation angle at t = 0 [rad] (0: ECI and ECEF coincide at t = 0).
        gravity, atmosphere, wind: the models.
    """

    shape: AbstractEarthShape = EllipsoidEarth()
    omega: Float[Array, ""] = WGS84_OMEGA
    angle0: Float[Array, ""] = 0.0
    gravity: AbstractGravity = eqx.field(default_factory=ZonalGravity.wgs84)
    atmosphere: AbstractAtmosphere = USStandardAtmosphere1976()
    wind: AbstractWind = NoWind()

    def __check_init__(self):
        check_finite("omega", self.omega)
        check_finite("angle0", self.angle0)
        if isinstance(self.shape, FlatEarth) and not isinstance(self.omega, jnp.ndarray):
            if self.omega != 0.0:
                raise ValueError(f"omega must be 0 on a FlatEarth, got {self.omega}")

    # --- ready-made environments ---------------------------------------------------------

    @classmethod
    def wgs84(cls, wind: AbstractWind = NoWind(), **kw) -> Environment:
        """WGS 84 ellipsoid and rate, J2-J4 zonal gravity, US 1976 atmosphere."""
        return cls(wind=wind, **kw)

    @classmethod
    def nesc(cls, wind: AbstractWind = NoWind(), **kw) -> Environment:
        """The NESC check cases' Earth: WGS 84 ellipsoid, their mu, J2 and Earth rate."""
        return cls(omega=NESC_OMEGA, gravity=J2Gravity.nesc(), wind=wind, **kw)

    @classmethod
    def spherical(
        cls, radius: float = WGS84_A, omega: float = 0.0, gravity=None, **kw
    ) -> Environment:
        """A sphere of `radius` rotating at `omega`, inverse-square gravity by default."""
        gravity = PointMassGravity() if gravity is None else gravity
        return cls(shape=EllipsoidEarth.sphere(radius), omega=omega, gravity=gravity, **kw)

    @classmethod
    def flat(cls, g: float = 9.80665, atmosphere=Vacuum(), **kw) -> Environment:
        """Flat non-rotating Earth, uniform gravity g [m/s^2] downwards, vacuum by default."""
        return cls(
            shape=FlatEarth(),
            omega=0.0,
            gravity=UniformGravity(g=g, direction=(-1.0, 0.0, 0.0)),
            atmosphere=atmosphere,
            **kw,
        )

    # --- frames --------------------------------------------------------------------------

    def rotation_angle(self, t):
        """Earth rotation angle Omega(t) = angle0 + omega t [rad]."""
        return self.angle0 + self.omega * t

    def dcm_ei(self, t) -> Float[Array, "3 3"]:
        """C_ei(t) = R3(Omega(t)), mapping ECI-expressed vectors into ECEF."""
        return frames.dcm_ei(self.rotation_angle(t))

    def geodetic(self, t, r_i) -> tuple[Array, Array, Array]:
        """(geodetic latitude [rad], longitude [rad], height [m]) of the ECI position r_i [m]
        at time t [s]: the shape's `geodetic` of the ECEF position C_ei(t) r_i (an event's
        or a saved state's ground point and altitude)."""
        return self.shape.geodetic(self.dcm_ei(t) @ r_i)

    def local_level(self, t, r_i) -> tuple[Array, Array, Float[Array, "3 3"]]:
        """(geodetic latitude [rad], height [m], C_ni) at the ECI position r_i [m] at time t
        [s]; C_ni maps ECI-expressed vectors into the local North-East-Down axes.

        On a shape symmetric about the spin axis (`AbstractEarthShape.axisymmetric`, the
        ellipsoid) none of them depends on the Earth's rotation angle: they are the shape's
        geodetic latitude, height and axes of r_i itself, computed without the angle's sine
        and cosine, which the vector field would otherwise take at every evaluation
        (`dynamics.conditions`). They equal the ECEF route's, C_ni = C_ne(lat, lon) C_ei, to
        round-off, except exactly on the spin axis (x = y = 0), where north is undefined and
        each route takes longitude 0 in its own frame: there C_ni's East is ECI's y, where
        `Conditions.dcm_ne` takes ECEF's (a state off the axis by 1e-9 m already has its own
        north). Any other shape goes through ECEF.
        """
        if self.shape.axisymmetric:
            lat, _, h, c_ni = self.shape.geodetic_ned(r_i)
            return lat, h, c_ni
        c_ei = self.dcm_ei(t)
        lat, _, h, c_ne = self.shape.geodetic_ned(c_ei @ r_i)
        return lat, h, c_ne @ c_ei

    def omega_i(self) -> Float[Array, "3"]:
        """Earth's angular velocity vector [rad/s] (ECI = ECEF components)."""
        return jnp.stack([0.0, 0.0, jnp.asarray(self.omega, dtype=float)])


class Conditions(eqx.Module):
    """The environment as seen from the vehicle at one state (what loads and laws may use)."""

    r_e: Float[Array, "3"]  # ECEF position [m]
    v_e: Float[Array, "3"]  # Earth-relative velocity, ECEF axes [m/s]
    v_rel_i: Float[Array, "3"]  # Earth-relative velocity, ECI axes [m/s] (= dcm_ei.T @ v_e)
    latitude: Float[Array, ""]  # geodetic [rad]
    longitude: Float[Array, ""]  # [rad]
    altitude: Float[Array, ""]  # geodetic height [m]
    dcm_ne: Float[Array, "3 3"]  # ECEF -> NED
    dcm_ni: Float[Array, "3 3"]  # ECI -> NED (= dcm_ne @ dcm_ei off the spin axis)
    dcm_ei: Float[Array, "3 3"]  # ECI -> ECEF
    dcm_ib: Float[Array, "3 3"]  # body -> ECI
    atmosphere: AtmosphereState
    wind_n: Float[Array, "3"]  # wind velocity, NED [m/s]
    air: AirData
    gravity_i: Float[Array, "3"]  # gravitational acceleration, ECI [m/s^2]
    omega_i: Float[Array, "3"]  # Earth's angular velocity, ECI [rad/s]
