"""Earth gravity models: point mass, J2, general zonal harmonics, and a uniform field.

Every model gives the gravitational potential energy per unit mass U [m^2/s^2] and the
gravitational acceleration g = -grad U [m/s^2] at a position r [m] measured from the Earth's
centre. Gravitational only: the centrifugal term of a rotating frame is not included
(the equations of motion are written in ECI; see DESIGN.md section 4).

Zonal field (axisymmetric about the spin axis z; Vallado, *Fundamentals of Astrodynamics
and Applications*, 4th ed., sec. 8.7; MATLAB Aerospace Toolbox ``gravityzonal``)::

    U(r) = -(mu / r) [1 - sum_{n=2..N} J_n (a / r)^n P_n(s)],     s = z / r = sin(phi_gc)

with P_n the Legendre polynomials, phi_gc the geocentric latitude, a the reference
(equatorial) radius. Its gradient, in closed form (using (n+1) P_n + s P_n' = P_{n+1}')::

    g(r) = -(mu / r^2) { r_hat [1 - sum J_n (a/r)^n P'_{n+1}(s)]
                         + z_hat  sum J_n (a/r)^n P'_n(s) }

For J2 alone this is the textbook form (Vallado sec. 8.7)::

    g_x = -mu x / r^3 [1 - 1.5 J2 (a/r)^2 (5 z^2/r^2 - 1)]      (g_y likewise with y)
    g_z = -mu z / r^3 [1 - 1.5 J2 (a/r)^2 (5 z^2/r^2 - 3)]

P_n and P_n' come from Bonnet's recursion (n+1) P_{n+1} = (2n+1) s P_n - n P_{n-1} and
P'_{n+1} = s P'_n + (n+1) P_n, unrolled to the (static) degree of the model.

Because the field is axisymmetric about z it can be evaluated in ECI or ECEF alike: pass r in
either frame and the acceleration comes back in that same frame.

Constants (SI):

- ``ZonalGravity.wgs84()``: mu = 3.986004418e14 m^3/s^2, a = 6378137 m (NIMA TR8350.2) and
  J2, J3, J4 of MATLAB's Zonal Harmonic Gravity Model block (``gravityzonal`` defaults).
- ``ZonalGravity.nesc()`` / ``J2Gravity.nesc()``: mu = 3.986004418e14 m^3/s^2, a = 6378137 m,
  J2 = 1.08262982e-3 of the NASA NESC 6-DOF check cases (NASA/TM-2015-218675, App. A).

All functions broadcast over leading axes of r (shape (..., 3)) and are jit/vmap/grad safe.
At the Earth's centre (r = 0), where the field is singular, U and g are returned as 0 (never
NaN); nowhere else is there a singularity, the poles (x = y = 0) included.
"""

import abc

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from launchjax.constants import (
    G0,
    NESC_J2,
    NESC_MU,
    WGS84_A,
    WGS84_MU,
    ZONAL_J2,
    ZONAL_J3,
    ZONAL_J4,
)
from launchjax.numerics import (
    check_finite,
    check_nonnegative,
    check_positive,
    check_shape,
    is_concrete,
    require_x64,
    safe_norm,
)

__all__ = [
    "AbstractGravity",
    "PointMassGravity",
    "J2Gravity",
    "ZonalGravity",
    "UniformGravity",
    "gravity_magnitude",
]


class AbstractGravity(eqx.Module):
    """A gravitational field: potential U(r) [m^2/s^2] and acceleration g = -grad U [m/s^2]."""

    @abc.abstractmethod
    def potential(self, r: Float[ArrayLike, "... 3"]) -> Float[Array, "..."]:
        """Potential energy per unit mass U [m^2/s^2] at r [m] (Earth-centred), shape (...)."""

    @abc.abstractmethod
    def acceleration(self, r: Float[ArrayLike, "... 3"]) -> Float[Array, "... 3"]:
        """Gravitational acceleration g = -grad U [m/s^2] at r [m], same frame as r."""


def gravity_magnitude(model: AbstractGravity, r: Float[ArrayLike, "... 3"]) -> Float[Array, "..."]:
    """|g(r)| [m/s^2] of `model` at r [m], shape (...)."""
    return safe_norm(model.acceleration(r))


# --- Shared kernels ---------------------------------------------------------------------


def _radius(r: Array) -> tuple[Array, Array, Array]:
    """(|r|, 1/|r|, ok) with 1/|r| = 0 and ok = False at the origin (gradient-safe)."""
    rn = safe_norm(r)
    ok = rn > 0
    inv_r = jnp.where(ok, 1.0 / jnp.where(ok, rn, 1.0), 0.0)
    return rn, inv_r, ok


def _legendre(s: Array, n_max: int) -> tuple[list[Array], list[Array]]:
    """P_0..P_{n_max}(s) and their derivatives P'_0..P'_{n_max}(s) by Bonnet's recursion."""
    p = [jnp.ones_like(s), s]
    dp = [jnp.zeros_like(s), jnp.ones_like(s)]
    for n in range(1, n_max):
        p.append(((2 * n + 1) * s * p[n] - n * p[n - 1]) / (n + 1))
        dp.append(s * dp[n] + (n + 1) * p[n])
    return p[: n_max + 1], dp[: n_max + 1]


def _zonal_potential(mu, radius, j, r) -> Array:
    """U = -(mu/r)[1 - sum_n J_n (a/r)^n P_n(z/r)]; j = [J2, J3, ...]."""
    r = jnp.asarray(r)
    n_max = j.shape[0] + 1
    _, inv_r, ok = _radius(r)
    s = r[..., 2] * inv_r
    p, _ = _legendre(s, n_max)
    rho = radius * inv_r
    pert = jnp.zeros_like(s)
    for n in range(2, n_max + 1):
        pert = pert + j[n - 2] * rho**n * p[n]
    return jnp.where(ok, -mu * inv_r * (1.0 - pert), 0.0)


def _zonal_acceleration(mu, radius, j, r) -> Array:
    """Closed-form g = -grad U of the zonal field (see the module docstring)."""
    r = jnp.asarray(r)
    n_max = j.shape[0] + 1
    _, inv_r, _ = _radius(r)
    r_hat = r * inv_r[..., None]
    s = r_hat[..., 2]
    _, dp = _legendre(s, n_max + 1)
    rho = radius * inv_r
    radial = jnp.ones_like(s)
    axial = jnp.zeros_like(s)
    for n in range(2, n_max + 1):
        c = j[n - 2] * rho**n
        radial = radial - c * dp[n + 1]
        axial = axial + c * dp[n]
    scale = -mu * inv_r**2
    z_hat = jnp.zeros(3, dtype=r_hat.dtype).at[2].set(1.0)
    return scale[..., None] * (radial[..., None] * r_hat + axial[..., None] * z_hat)


def _as_float(x) -> Array:
    return jnp.asarray(x, dtype=float)


def _check_scalar(name: str, x) -> None:
    if np.ndim(x) != 0:
        raise ValueError(f"{name} must be a scalar, got shape {np.shape(x)}")


# --- Models -----------------------------------------------------------------------------


class PointMassGravity(AbstractGravity):
    """Spherical Earth: U = -mu / r, g = -mu r / r^3.

    Args:
        mu: gravitational parameter GM [m^3/s^2], > 0. Default WGS 84.
    """

    mu: Float[Array, ""]

    def __init__(self, mu: ArrayLike = WGS84_MU):
        require_x64()
        _check_scalar("mu", mu)
        check_positive("mu", mu)
        self.mu = _as_float(mu)

    def potential(self, r):
        _, inv_r, ok = _radius(jnp.asarray(r))
        return jnp.where(ok, -self.mu * inv_r, 0.0)

    def acceleration(self, r):
        r = jnp.asarray(r)
        _, inv_r, _ = _radius(r)
        return (-self.mu * inv_r**3)[..., None] * r


class J2Gravity(AbstractGravity):
    """Oblate Earth to second degree: U = -(mu/r)[1 - J2 (a/r)^2 P_2(z/r)].

    Args:
        mu: gravitational parameter GM [m^3/s^2], > 0.
        radius: reference (equatorial) radius a [m], > 0.
        j2: second zonal harmonic J2 [-], finite.
    """

    mu: Float[Array, ""]
    radius: Float[Array, ""]
    j2: Float[Array, ""]

    def __init__(
        self, mu: ArrayLike = WGS84_MU, radius: ArrayLike = WGS84_A, j2: ArrayLike = ZONAL_J2
    ):
        require_x64()
        for name, v in (("mu", mu), ("radius", radius), ("j2", j2)):
            _check_scalar(name, v)
        check_positive("mu", mu)
        check_positive("radius", radius)
        check_finite("j2", j2)
        self.mu, self.radius, self.j2 = _as_float(mu), _as_float(radius), _as_float(j2)

    @classmethod
    def wgs84(cls) -> "J2Gravity":
        """WGS 84 mu and a with MATLAB gravityzonal's J2 = 1.08262668e-3."""
        return cls(WGS84_MU, WGS84_A, ZONAL_J2)

    @classmethod
    def nesc(cls) -> "J2Gravity":
        """NASA NESC check-case constants (NASA/TM-2015-218675): mu, a, J2 = 1.08262982e-3."""
        return cls(NESC_MU, WGS84_A, NESC_J2)

    def potential(self, r):
        return _zonal_potential(self.mu, self.radius, self.j2[None], r)

    def acceleration(self, r):
        r = jnp.asarray(r)
        _, inv_r, _ = _radius(r)
        s2 = (r[..., 2] * inv_r) ** 2
        k = 1.5 * self.j2 * (self.radius * inv_r) ** 2
        base = -self.mu * inv_r**3
        fxy = base * (1.0 - k * (5.0 * s2 - 1.0))
        fz = base * (1.0 - k * (5.0 * s2 - 3.0))
        return jnp.stack([fxy * r[..., 0], fxy * r[..., 1], fz * r[..., 2]], axis=-1)


class ZonalGravity(AbstractGravity):
    """Zonal harmonics to any degree: U = -(mu/r)[1 - sum_{n>=2} J_n (a/r)^n P_n(z/r)].

    Args:
        mu: gravitational parameter GM [m^3/s^2], > 0.
        radius: reference (equatorial) radius a [m], > 0.
        j: 1-D array [J2, J3, ..., JN] [-], finite; its length (the degree N - 1) is static.
            An empty array gives the point-mass field.
    """

    mu: Float[Array, ""]
    radius: Float[Array, ""]
    j: Float[Array, " n"]

    def __init__(
        self,
        mu: ArrayLike = WGS84_MU,
        radius: ArrayLike = WGS84_A,
        j: ArrayLike = (ZONAL_J2, ZONAL_J3, ZONAL_J4),
    ):
        require_x64()
        _check_scalar("mu", mu)
        _check_scalar("radius", radius)
        if np.ndim(j) != 1:
            raise ValueError(f"j must be 1-D [J2, J3, ...], got shape {np.shape(j)}")
        check_positive("mu", mu)
        check_positive("radius", radius)
        check_finite("j", j)
        self.mu, self.radius, self.j = _as_float(mu), _as_float(radius), _as_float(j)

    @classmethod
    def wgs84(cls) -> "ZonalGravity":
        """WGS 84 mu, a and J2..J4 of MATLAB's Zonal Harmonic Gravity Model block."""
        return cls(WGS84_MU, WGS84_A, (ZONAL_J2, ZONAL_J3, ZONAL_J4))

    @classmethod
    def nesc(cls) -> "ZonalGravity":
        """NASA NESC check-case constants (NASA/TM-2015-218675): mu, a, J2 only."""
        return cls(NESC_MU, WGS84_A, (NESC_J2,))

    @property
    def degree(self) -> int:
        """Highest zonal degree N of the model (1 for a point mass)."""
        return self.j.shape[0] + 1

    def potential(self, r):
        return _zonal_potential(self.mu, self.radius, self.j, r)

    def acceleration(self, r):
        return _zonal_acceleration(self.mu, self.radius, self.j, r)


class UniformGravity(AbstractGravity):
    """Uniform (flat-Earth) field: g = g0 * direction everywhere, U = -g . r.

    Args:
        g: magnitude [m/s^2], >= 0. Default standard gravity 9.80665.
        direction: direction of g, shape (3,), any non-zero length (normalised here),
            in the frame the positions will be given in. Default -z.
    """

    g: Float[Array, ""]
    direction: Float[Array, "3"]

    def __init__(self, g: ArrayLike = G0, direction: ArrayLike = (0.0, 0.0, -1.0)):
        require_x64()
        _check_scalar("g", g)
        check_nonnegative("g", g)
        if np.ndim(direction) != 1:
            raise ValueError(f"direction must have shape (3,), got shape {np.shape(direction)}")
        check_shape("direction", jnp.asarray(direction), (3,))
        check_finite("direction", direction)
        if is_concrete(direction) and not np.any(np.asarray(direction) != 0):
            raise ValueError("direction must be a non-zero vector, got [0, 0, 0]")
        d = _as_float(direction)
        self.g = _as_float(g)
        self.direction = d / safe_norm(d)

    @property
    def vector(self) -> Float[Array, "3"]:
        """The constant acceleration vector g * direction [m/s^2]."""
        return self.g * self.direction

    def potential(self, r):
        return -jnp.sum(jnp.asarray(r) * self.vector, axis=-1)

    def acceleration(self, r):
        return jnp.broadcast_to(self.vector, np.shape(r))
