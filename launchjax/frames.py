"""Reference frames, the Earth ellipsoid and the transformations between them.

Conventions (DESIGN.md section 2). SI units and radians throughout. The suffix of a name says
the frame a vector is expressed in:

- ``_i`` ECI: origin at the Earth's centre, z along the spin axis, x towards the vernal
  equinox (J2000; precession and nutation neglected).
- ``_e`` ECEF (the seed's ECF): x through Greenwich on the equator, z the spin axis.
- ``_g`` geographic Up-East-North (the seed's EG) at a point of geodetic latitude phi and
  longitude lambda.
- ``_n`` North-East-Down (NED) at the same point.

A direction cosine matrix ``C_xy`` maps a vector expressed in y into x: ``v_x = C_xy @ v_y``.

Earth rotation. The rotation angle is ``Omega(t) = Omega0 + omega_E t`` and seed eq. (1) is::

    R3(Omega) = [[ cos Omega, sin Omega, 0],
                 [-sin Omega, cos Omega, 0],
                 [ 0,         0,         1]]

R3(Omega) maps ECI components into ECEF components, so by the naming rule it is
``C_ei = R3(Omega)`` (``r_e = C_ei r_i``) and ``C_ie = C_ei^T``. (DESIGN.md writes
"C_ie = R3(Omega)"; the matrix is the same, only the name follows the rule here.)
Velocities: ``v_e = C_ei (v_i - w_E x r_i)`` with ``w_E = [0, 0, omega_E]``.

Ellipsoid (semi-major axis a, flattening f): ``b = a (1 - f)``, ``e^2 = f (2 - f)``,
``e'^2 = e^2 / (1 - e^2)``, prime-vertical radius ``N(phi) = a / sqrt(1 - e^2 sin^2 phi)``::

    x = (N + h) cos phi cos lambda,  y = (N + h) cos phi sin lambda,  z = (N (1 - e^2) + h) sin phi

The inverse uses Bowring's (1976) formula iterated a fixed number of times on the parametric
latitude beta (``tan beta = (1 - f) tan phi``), started from ``tan beta0 = a z / (b p)``::

    tan phi = (z + e'^2 b sin^3 beta) / (p - e^2 a cos^3 beta),   p = sqrt(x^2 + y^2)
    h = p cos phi + z sin phi - a sqrt(1 - e^2 sin^2 phi)

written with (cos, sin) pairs instead of trigonometric functions. Two iterations (the
default) reach float64 round-off for WGS84 from -10 km to 2000 km: latitude within 2.2e-16
rad and height within 3.7e-9 m of the geodetic point converted (the conversion's own
round-off; one iteration leaves 2.5e-9 rad, a third changes nothing). The vector field
converts at every evaluation, where a third iteration cost 5-10 % of the Falcon 9 vector
field (0.60-0.62 against 0.55-0.57 us; 2-core VM, 2026-12-24). There is no loop on a
tolerance, so it is differentiable and vmappable, and the height formula is well conditioned
at every latitude including the poles. It is exact for a sphere (f = 0). Points within
~a e^2 (43 km for WGS84) of the Earth's centre give finite but meaningless results.

Local frames at (phi, lambda), seed eq. (2), rows Up, East, North::

    C_ge = [[ cos phi cos lambda,  cos phi sin lambda, sin phi],
            [-sin lambda,          cos lambda,         0      ],
            [-sin phi cos lambda, -sin phi sin lambda, cos phi]]  = R2(-phi) R3(lambda)

and ``C_ne`` has rows North, East, Down (= -Up). The two local frames at one point differ by a
fixed permutation, ``v_g = C_gn v_n`` with ``C_gn = [[0, 0, -1], [0, 1, 0], [1, 0, 0]]``
(`DCM_GN`, `uen_from_ned`, `ned_from_uen`).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from launchjax.constants import WGS84_A, WGS84_F, WGS84_OMEGA
from launchjax.numerics import (
    check_finite,
    check_positive,
    check_shape,
    is_concrete,
    safe_atan2,
    safe_norm,
    safe_normalize,
)

# Shape aliases (module level, so linters do not parse the shape strings).
Scalar = Float[Array, ""]
Mat33 = Float[Array, "... 3 3"]
Vec3 = Float[Array, "... 3"]
Vec3Like = Float[ArrayLike, "... 3"]

__all__ = [
    "Ellipsoid",
    "WGS84",
    "earth_rotation_angle",
    "dcm_ei",
    "dcm_ie",
    "eci_to_ecef",
    "ecef_to_eci",
    "eci_to_ecef_velocity",
    "ecef_to_eci_velocity",
    "geodetic_to_ecef",
    "ecef_to_geodetic",
    "ecef_to_geodetic_ned",
    "geocentric_latitude",
    "dcm_ge",
    "dcm_eg",
    "dcm_ne",
    "dcm_en",
    "DCM_GN",
    "uen_from_ned",
    "ned_from_uen",
]


class Ellipsoid(eqx.Module):
    """Reference ellipsoid of revolution about the z axis.

    Attributes:
        a: semi-major (equatorial) axis [m], > 0.
        f: flattening (a - b) / a [-], 0 <= f < 1 (0 is a sphere).

    Both are PyTree leaves (float64 scalars), so ``jax.grad``/``vmap``/``eqx.tree_at`` reach
    them. Concrete values are validated; a ``ValueError`` names the offending field.
    """

    a: Scalar
    f: Scalar

    def __init__(self, a: ArrayLike, f: ArrayLike):
        check_positive("a", a)
        check_finite("f", f)
        if is_concrete(f) and not np.all((np.asarray(f) >= 0) & (np.asarray(f) < 1)):
            raise ValueError(f"f must satisfy 0 <= f < 1, got {f!r}")
        self.a = jnp.asarray(a, dtype=float)
        self.f = jnp.asarray(f, dtype=float)

    @classmethod
    def sphere(cls, radius: ArrayLike) -> Ellipsoid:
        """A sphere of the given radius [m] (f = 0)."""
        return cls(radius, 0.0)

    @property
    def b(self) -> Array:
        """Semi-minor (polar) axis a (1 - f) [m]."""
        return self.a * (1.0 - self.f)

    @property
    def e2(self) -> Array:
        """First eccentricity squared f (2 - f) [-]."""
        return self.f * (2.0 - self.f)

    @property
    def ep2(self) -> Array:
        """Second eccentricity squared e^2 / (1 - e^2) [-]."""
        return self.e2 / (1.0 - self.e2)


WGS84 = Ellipsoid(WGS84_A, WGS84_F)
"""The WGS 84 ellipsoid (NIMA TR8350.2 Table 3.1)."""


def _matvec(c: Array, v: Array) -> Array:
    """c @ v over broadcast leading axes: (..., 3, 3), (..., 3) -> (..., 3)."""
    return jnp.matmul(c, v[..., None])[..., 0]


def _rows(*rows) -> Array:
    """Stack broadcastable scalar entries into (..., n, m) matrices, row by row."""
    entries = jnp.broadcast_arrays(*[jnp.asarray(x, dtype=float) for row in rows for x in row])
    m = len(rows[0])
    stacked = [jnp.stack(entries[k * m : (k + 1) * m], axis=-1) for k in range(len(rows))]
    return jnp.stack(stacked, axis=-2)


# --- Earth rotation: ECI <-> ECEF -----------------------------------------------------------


def earth_rotation_angle(
    t: ArrayLike, omega: ArrayLike = WGS84_OMEGA, angle0: ArrayLike = 0.0
) -> Array:
    """Earth rotation angle Omega(t) = angle0 + omega t [rad].

    Args:
        t: time since the epoch at which the angle is angle0 [s], any shape.
        omega: Earth rotation rate [rad/s].
        angle0: rotation angle (ECI x to ECEF x, about z) at t = 0 [rad].
    """
    return jnp.asarray(angle0, dtype=float) + jnp.asarray(omega, dtype=float) * jnp.asarray(t)


def dcm_ei(angle: ArrayLike) -> Mat33:
    """C_ei = R3(Omega), ECI -> ECEF (seed eq. 1): r_e = C_ei @ r_i. Shape angle.shape + (3, 3)."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return _rows((c, s, 0.0), (-s, c, 0.0), (0.0, 0.0, 1.0))


def dcm_ie(angle: ArrayLike) -> Mat33:
    """C_ie = R3(Omega)^T, ECEF -> ECI: r_i = C_ie @ r_e."""
    return jnp.swapaxes(dcm_ei(angle), -1, -2)


def eci_to_ecef(r_i: Vec3Like, angle: ArrayLike) -> Vec3:
    """Position (or any free vector) ECI -> ECEF: r_e = C_ei(Omega) r_i.

    Args:
        r_i: vector in ECI [m], shape (..., 3).
        angle: Earth rotation angle Omega [rad], broadcastable against r_i.shape[:-1].
    """
    check_shape("r_i", r_i, (3,))
    return _matvec(dcm_ei(angle), jnp.asarray(r_i))


def ecef_to_eci(r_e: Vec3Like, angle: ArrayLike) -> Vec3:
    """Position (or any free vector) ECEF -> ECI: r_i = C_ie(Omega) r_e."""
    check_shape("r_e", r_e, (3,))
    return _matvec(dcm_ie(angle), jnp.asarray(r_e))


def _cross_omega(omega: ArrayLike, r: Array) -> Array:
    """[0, 0, omega] x r."""
    omega = jnp.asarray(omega, dtype=float)
    return jnp.stack([-omega * r[..., 1], omega * r[..., 0], jnp.zeros_like(r[..., 2])], -1)


def eci_to_ecef_velocity(
    r_i: Vec3Like,
    v_i: Vec3Like,
    angle: ArrayLike,
    omega: ArrayLike = WGS84_OMEGA,
) -> Vec3:
    """Inertial velocity -> Earth-relative velocity in ECEF: v_e = C_ei (v_i - w_E x r_i).

    Args:
        r_i: position in ECI [m], shape (..., 3).
        v_i: inertial velocity in ECI [m/s], shape (..., 3).
        angle: Earth rotation angle Omega [rad].
        omega: Earth rotation rate omega_E [rad/s]; w_E = [0, 0, omega_E].
    """
    check_shape("r_i", r_i, (3,))
    check_shape("v_i", v_i, (3,))
    r_i, v_i = jnp.asarray(r_i), jnp.asarray(v_i)
    return _matvec(dcm_ei(angle), v_i - _cross_omega(omega, r_i))


def ecef_to_eci_velocity(
    r_e: Vec3Like,
    v_e: Vec3Like,
    angle: ArrayLike,
    omega: ArrayLike = WGS84_OMEGA,
) -> Vec3:
    """Earth-relative ECEF velocity -> inertial velocity in ECI: v_i = C_ie (v_e + w_E x r_e).

    The inverse of `eci_to_ecef_velocity` (w_E is along z, so w_E x r has the same form in
    both frames). Arguments as there, with r_e [m] and v_e [m/s] in ECEF.
    """
    check_shape("r_e", r_e, (3,))
    check_shape("v_e", v_e, (3,))
    r_e, v_e = jnp.asarray(r_e), jnp.asarray(v_e)
    return _matvec(dcm_ie(angle), v_e + _cross_omega(omega, r_e))


# --- Geodetic coordinates ------------------------------------------------------------------


def geodetic_to_ecef(
    lat: ArrayLike, lon: ArrayLike, h: ArrayLike, ellipsoid: Ellipsoid = WGS84
) -> Vec3:
    """Geodetic latitude, longitude, height -> ECEF position (closed form).

    Args:
        lat: geodetic latitude phi [rad], in [-pi/2, pi/2].
        lon: longitude lambda [rad], east positive.
        h: height above the ellipsoid along its normal [m].
        ellipsoid: the reference ellipsoid (default WGS84).

    Returns:
        r_e [m], shape broadcast(lat, lon, h).shape + (3,).
    """
    lat, lon, h = (jnp.asarray(x, dtype=float) for x in (lat, lon, h))
    a, e2 = ellipsoid.a, ellipsoid.e2
    sl, cl = jnp.sin(lat), jnp.cos(lat)
    n = a / jnp.sqrt(1.0 - e2 * sl * sl)
    x = (n + h) * cl * jnp.cos(lon)
    y = (n + h) * cl * jnp.sin(lon)
    z = (n * (1.0 - e2) + h) * sl
    return jnp.stack(jnp.broadcast_arrays(x, y, z), axis=-1)


def ecef_to_geodetic(
    r_e: Vec3Like, ellipsoid: Ellipsoid = WGS84, iterations: int = 2
) -> tuple[Array, Array, Array]:
    """ECEF position -> (geodetic latitude [rad], longitude [rad], height [m]).

    Bowring's formula iterated a fixed number of times (see the module docstring). Finite
    values and gradients everywhere, including on the polar axis (x = y = 0, where the
    longitude is defined as 0 and its gradient is 0) and for a sphere.

    Args:
        r_e: position in ECEF [m], shape (..., 3).
        ellipsoid: the reference ellipsoid (default WGS84).
        iterations: number of Bowring iterations (static); 2 reach float64 round-off for
            WGS84 between -10 km and 2000 km.

    Returns:
        (lat, lon, h), each of shape r_e.shape[:-1]; lon in (-pi, pi].
    """
    geodetic, _, _ = _bowring(r_e, ellipsoid, iterations)
    return geodetic


def ecef_to_geodetic_ned(
    r_e: Vec3Like, ellipsoid: Ellipsoid = WGS84, iterations: int = 2
) -> tuple[Array, Array, Array, Mat33]:
    """`ecef_to_geodetic` and the local `dcm_ne` there, without trigonometric functions.

    Bowring's iteration ends with the unit normal (cos phi, sin phi), and (x, y) / p is
    (cos lambda, sin lambda): C_ne is built from these directly, equal to
    ``dcm_ne(lat, lon)`` to round-off, without the sines and cosines of the angles. The
    vector field needs C_ne at every evaluation, and a profile of the Falcon 9 flight had a
    fifth of its time in the maths library's sincos and atan2; with this (and sin(alpha_t)
    computed without sin, `aero.AxisymmetricTables`) the flight took 9.8-9.9 against
    10.7-10.8 ms (2-core VM, 2026-12-14, medians of 41). On the polar axis the longitude is
    0, as in `ecef_to_geodetic`.

    Returns:
        (lat, lon, h, C_ne): as `ecef_to_geodetic`, and C_ne of shape r_e.shape[:-1] + (3, 3).
    """
    (lat, lon, h), (cp, sp), (x, y, p) = _bowring(r_e, ellipsoid, iterations)
    off_axis = p > 0
    p_safe = jnp.where(off_axis, p, 1.0)
    cl = jnp.where(off_axis, x / p_safe, 1.0)
    sl = jnp.where(off_axis, y / p_safe, 0.0)
    return lat, lon, h, _ned_rows(sp, cp, sl, cl)


def _bowring(r_e, ellipsoid: Ellipsoid, iterations: int):
    """((lat, lon, h), (cos lat, sin lat), (x, y, p = sqrt(x^2 + y^2))) by Bowring's
    iteration (module docstring): what `ecef_to_geodetic` and `ecef_to_geodetic_ned` share."""
    check_shape("r_e", r_e, (3,))
    r_e = jnp.asarray(r_e, dtype=float)
    x, y, z = r_e[..., 0], r_e[..., 1], r_e[..., 2]
    a, b, f, e2, ep2 = ellipsoid.a, ellipsoid.b, ellipsoid.f, ellipsoid.e2, ellipsoid.ep2
    p = safe_norm(r_e[..., :2])
    lon = safe_atan2(y, x)
    # (cos beta, sin beta) of the parametric latitude, and (X, Y) along the normal direction.
    beta = safe_normalize(jnp.stack([b * p, a * z], axis=-1))
    X, Y = p, z
    for _ in range(iterations):
        cb, sb = beta[..., 0], beta[..., 1]
        X = p - e2 * a * cb**3
        Y = z + ep2 * b * sb**3
        beta = safe_normalize(jnp.stack([X, (1.0 - f) * Y], axis=-1))
    lat = safe_atan2(Y, X)
    normal = safe_normalize(jnp.stack([X, Y], axis=-1))
    cp, sp = normal[..., 0], normal[..., 1]
    h = p * cp + z * sp - a * jnp.sqrt(1.0 - e2 * sp * sp)
    return (lat, lon, h), (cp, sp), (x, y, p)


def geocentric_latitude(r_e: Vec3Like) -> Array:
    """Geocentric latitude atan2(z, sqrt(x^2 + y^2)) [rad] of an ECEF (or ECI) position.

    Returns shape r_e.shape[:-1]; 0 (with zero gradient) at the origin.
    """
    check_shape("r_e", r_e, (3,))
    r_e = jnp.asarray(r_e, dtype=float)
    return safe_atan2(r_e[..., 2], safe_norm(r_e[..., :2]))


# --- Local-level frames --------------------------------------------------------------------


def dcm_ge(lat: ArrayLike, lon: ArrayLike) -> Mat33:
    """C_ge, ECEF -> geographic Up-East-North (seed eq. 2): v_g = C_ge @ v_e.

    Args:
        lat: geodetic latitude [rad]; lon: longitude [rad]; broadcast together.

    Returns:
        Shape broadcast(lat, lon).shape + (3, 3); rows are Up, East, North in ECEF.
    """
    sp, cp = jnp.sin(lat), jnp.cos(lat)
    sl, cl = jnp.sin(lon), jnp.cos(lon)
    return _rows((cp * cl, cp * sl, sp), (-sl, cl, 0.0), (-sp * cl, -sp * sl, cp))


def dcm_eg(lat: ArrayLike, lon: ArrayLike) -> Mat33:
    """C_eg = C_ge^T, Up-East-North -> ECEF: v_e = C_eg @ v_g."""
    return jnp.swapaxes(dcm_ge(lat, lon), -1, -2)


def dcm_ne(lat: ArrayLike, lon: ArrayLike) -> Mat33:
    """C_ne, ECEF -> North-East-Down: v_n = C_ne @ v_e. Rows are North, East, Down in ECEF."""
    return _ned_rows(jnp.sin(lat), jnp.cos(lat), jnp.sin(lon), jnp.cos(lon))


def _ned_rows(sp, cp, sl, cl) -> Mat33:
    """C_ne from the sines and cosines of latitude (sp, cp) and longitude (sl, cl)."""
    return _rows((-sp * cl, -sp * sl, cp), (-sl, cl, 0.0), (-cp * cl, -cp * sl, -sp))


def dcm_en(lat: ArrayLike, lon: ArrayLike) -> Mat33:
    """C_en = C_ne^T, North-East-Down -> ECEF: v_e = C_en @ v_n."""
    return jnp.swapaxes(dcm_ne(lat, lon), -1, -2)


# NED -> Up-East-North at the same point: Up = -Down, East = East, North = North.
DCM_GN = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def uen_from_ned(v_n: Vec3Like) -> Vec3:
    """[Up, East, North] components of a vector given as [North, East, Down] (v_g = C_gn v_n)."""
    v = jnp.asarray(v_n, dtype=float)
    return jnp.stack([-v[..., 2], v[..., 1], v[..., 0]], axis=-1)


def ned_from_uen(v_g: Vec3Like) -> Vec3:
    """[North, East, Down] components of a vector given as [Up, East, North] (v_n = C_gn^T v_g)."""
    v = jnp.asarray(v_g, dtype=float)
    return jnp.stack([v[..., 2], v[..., 1], -v[..., 0]], axis=-1)
