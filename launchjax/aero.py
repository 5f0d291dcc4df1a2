"""Aerodynamic force and moment models.

Every model maps the air data at the current state (`AirData`) and the current CG position
to a force F_b [N] and a moment M_b [N m] about the CG, both in body axes. Positions are
body-axis coordinates [m] from the vehicle's body reference point (see `massprops`); a model's
moment reference point r_ref_b is transferred to the CG by M_cg = M_ref + (r_ref - r_cg) x F.

Angles (body axes x forward, y right, z down; v_air_b = [u, v, w] the air-relative velocity of
the vehicle):
    alpha   = atan2(w, u)                    angle of attack
    beta    = atan2(v, sqrt(u^2 + w^2))      sideslip (= asin(v / V))
    alpha_t = atan2(sqrt(v^2 + w^2), u)      total angle of attack
All are gradient-safe at V = 0 (they are 0 there).

Coefficient conventions:
    body axes (axisymmetric)  F_b = qbar S [-C_A, -C_N v/sqrt(v^2+w^2), -C_N w/sqrt(v^2+w^2)]
                              acting at the centre of pressure [x_cp, 0, 0]
    wind axes                 drag D = qbar S C_D opposite the air-relative velocity, lift
                              L = qbar S C_L perpendicular in the x-z body plane, side force
                              Y = qbar S C_Y along the wind y axis; moments
                              [C_l b, C_m c, C_n b] qbar S about r_ref_b, body axes.
    rate damping              C_l = C_lp p b/(2V), C_m = C_mq q c/(2V), C_n = C_nr r b/(2V),
                              V floored at v_min (the NESC brick's 0.5 ft/s).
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
    check_nonnegative,
    check_positive,
    check_shape,
    clamp,
    interp1d,
    interp_table,
    is_concrete,
    safe_atan2,
    safe_norm,
    safe_normalize,
    searchsorted,
)

__all__ = [
    "AirData",
    "air_data",
    "AbstractAerodynamics",
    "NoAerodynamics",
    "ConstantDrag",
    "RateDamping",
    "AxisymmetricTables",
    "WindAxisTables",
    "CompositeAerodynamics",
]


class AirData(eqx.Module):
    """Air data at one state. Angles [rad], speeds [m/s], rates [rad/s] in body axes."""

    v_air_b: Float[Array, "3"]  # air-relative velocity of the vehicle, body axes [m/s]
    airspeed: Float[Array, ""]  # true airspeed [m/s]
    mach: Float[Array, ""]
    qbar: Float[Array, ""]  # dynamic pressure 1/2 rho V^2 [Pa]
    alpha: Float[Array, ""]
    beta: Float[Array, ""]
    alpha_total: Float[Array, ""]
    density: Float[Array, ""]  # [kg/m^3]
    w_air_b: Float[Array, "3"]  # body rate relative to the air mass (the rotating Earth)
    w_b: Float[Array, "3"]  # inertial body rate


AIRSPEED_FLOOR = 1e-6
"""Airspeed [m/s] below which the flow angles are 0: the air-relative velocity of a vehicle
held on the pad is round-off (~1e-14 m/s, from integrating the Earth's rotation), and its
direction, an arbitrary alpha_t up to 180 deg, would reach the reported peaks."""


def air_data(v_air_b, density, speed_of_sound, w_air_b, w_b) -> AirData:
    """Air data from the air-relative velocity in body axes and the local atmosphere.

    alpha, beta and alpha_t are 0 below `AIRSPEED_FLOOR` (with zero derivatives)."""
    u, v, w = v_air_b[0], v_air_b[1], v_air_b[2]
    speed = safe_norm(v_air_b)
    moving = speed > AIRSPEED_FLOOR

    def angle(y, x):
        return jnp.where(moving, safe_atan2(y, x), 0.0)

    return AirData(
        v_air_b=v_air_b,
        airspeed=speed,
        mach=speed / speed_of_sound,
        qbar=0.5 * density * speed**2,
        alpha=angle(w, u),
        beta=angle(v, safe_norm(jnp.stack([u, w]))),
        alpha_total=angle(safe_norm(jnp.stack([v, w])), u),
        density=density,
        w_air_b=w_air_b,
        w_b=w_b,
    )


def _vector(name, value):
    value = jnp.asarray(value, dtype=float)
    check_shape(name, value, (3,))
    check_finite(name, value)
    return value


class AbstractAerodynamics(eqx.Module):
    """Aerodynamic loads: `loads(air, cg_b) -> (F_b [N], M_b about the CG [N m])`."""

    @abc.abstractmethod
    def loads(self, air: AirData, cg_b: Float[Array, "3"]) -> tuple[Array, Array]:
        """Force and moment about the CG, body axes."""


class NoAerodynamics(AbstractAerodynamics):
    """No aerodynamic loads (vacuum flight, or the NESC drag-free sphere)."""

    def loads(self, air, cg_b):
        zero = jnp.zeros(3) * air.qbar
        return zero, zero


class ConstantDrag(AbstractAerodynamics):
    """Drag of constant coefficient along the air-relative velocity: F = -qbar S C_D v_hat.

    Args:
        cd: drag coefficient C_D [-] (>= 0).
        area: reference area S [m^2] (> 0).
    """

    cd: Float[Array, ""]
    area: Float[Array, ""]

    def __init__(self, cd: ArrayLike, area: ArrayLike):
        check_nonnegative("cd", cd)
        check_positive("area", area)
        self.cd = jnp.asarray(cd, dtype=float)
        self.area = jnp.asarray(area, dtype=float)

    def loads(self, air, cg_b):
        force = -air.qbar * self.area * self.cd * safe_normalize(air.v_air_b)
        return force, jnp.zeros(3)


class RateDamping(AbstractAerodynamics):
    """Aerodynamic rate damping moments (no force), NESC brick model.

    L = qbar S b C_lp p b/(2V), M = qbar S c C_mq q c/(2V), N = qbar S b C_nr r b/(2V),
    with V = max(airspeed, v_min). The rate (p, q, r) is the body rate relative to the air
    (the rotating Earth) unless `inertial_rate=True` (both conventions appear among the NESC
    reference simulations; they differ by at most the Earth rate).

    Args:
        area, span, chord: reference area S [m^2], span b [m], chord c [m].
        clp, cmq, cnr: damping derivatives [1/rad] (negative damps).
        v_min: airspeed floor [m/s] (> 0) keeping the terms finite at rest.
        inertial_rate: static flag, damp the inertial rather than the air-relative rate.
    """

    area: Float[Array, ""]
    span: Float[Array, ""]
    chord: Float[Array, ""]
    clp: Float[Array, ""]
    cmq: Float[Array, ""]
    cnr: Float[Array, ""]
    v_min: Float[Array, ""]
    inertial_rate: bool = eqx.field(static=True, default=False)

    def __init__(self, area, span, chord, clp, cmq, cnr, v_min=0.1524, inertial_rate=False):
        for name, value in (("area", area), ("span", span), ("chord", chord), ("v_min", v_min)):
            check_positive(name, value)
        for name, value in (("clp", clp), ("cmq", cmq), ("cnr", cnr)):
            check_finite(name, value)
        self.area, self.span, self.chord = (jnp.asarray(x, float) for x in (area, span, chord))
        self.clp, self.cmq, self.cnr = (jnp.asarray(x, float) for x in (clp, cmq, cnr))
        self.v_min = jnp.asarray(v_min, dtype=float)
        self.inertial_rate = bool(inertial_rate)

    def loads(self, air, cg_b):
        rate = air.w_b if self.inertial_rate else air.w_air_b
        speed = jnp.maximum(air.airspeed, self.v_min)
        lengths = jnp.stack([self.span, self.chord, self.span])
        derivs = jnp.stack([self.clp, self.cmq, self.cnr])
        coeffs = derivs * rate * lengths / (2.0 * speed)
        moment = air.qbar * self.area * lengths * coeffs
        return jnp.zeros(3), moment


class AxisymmetricTables(AbstractAerodynamics):
    """Body-axis coefficients of an axisymmetric vehicle from tables in Mach and alpha_t.

    C_A(Mach, alpha_t) and C_N(Mach, alpha_t) bilinear, x_cp(Mach) linear, all clamped at
    the table ends. The normal force lies in the plane of the total angle of attack, opposite
    the lateral air velocity, and acts at r_cp = [x_cp, 0, 0] (body reference coordinates).

    Args:
        mach: (nm,) increasing Mach knots.
        alpha_total: (na,) increasing total-angle-of-attack knots [rad].
        ca, cn: (nm, na) axial and normal force coefficients [-].
        x_cp: (nm,) centre-of-pressure body x coordinate [m].
        area: reference area S [m^2].
    """

    mach: Float[Array, " nm"]
    alpha_total: Float[Array, " na"]
    ca: Float[Array, "nm na"]
    cn: Float[Array, "nm na"]
    x_cp: Float[Array, " nm"]
    area: Float[Array, ""]

    def __init__(self, mach, alpha_total, ca, cn, x_cp, area):
        self.mach = _knots("mach", mach, 0.0, np.inf, "[0, inf)")
        self.alpha_total = _knots("alpha_total", alpha_total, 0.0, np.pi, "[0, pi] rad")
        shape = (self.mach.shape[0], self.alpha_total.shape[0])
        self.ca = _table("ca", ca, shape)
        self.cn = _table("cn", cn, shape)
        self.x_cp = _table("x_cp", x_cp, shape[:1])
        check_positive("area", area)
        self.area = jnp.asarray(area, dtype=float)

    def loads(self, air, cg_b):
        ca = interp_table(air.mach, air.alpha_total, self.mach, self.alpha_total, self.ca)
        cn = interp_table(air.mach, air.alpha_total, self.mach, self.alpha_total, self.cn)
        # Normal force -qbar S C_N e_lat with e_lat = [0, v, w] / (V sin alpha_t), evaluated as
        # C_N / sin(alpha_t) times [0, v, w] / V so that its derivative stays exact at
        # alpha_t = 0 (where e_lat is undefined but the force is smooth): there
        # C_N / sin(alpha_t) -> dC_N/dalpha_t, the first table segment's slope.
        # sin(alpha_t) = |[v, w]| / V, without calling sin (0 at rest, as alpha_t is).
        moving = air.airspeed > 0
        lateral = air.v_air_b * jnp.array([0.0, 1.0, 1.0])
        lateral = jnp.where(moving, lateral / jnp.where(moving, air.airspeed, 1.0), 0.0)
        sin_t = safe_norm(lateral)
        small = sin_t < 1e-8
        dcn0 = (self.cn[:, 1] - self.cn[:, 0]) / (self.alpha_total[1] - self.alpha_total[0])
        cn_per_sin = jnp.where(
            small, interp1d(air.mach, self.mach, dcn0), cn / jnp.where(small, 1.0, sin_t)
        )
        qs = air.qbar * self.area
        force = qs * (-ca * jnp.array([1.0, 0.0, 0.0]) - cn_per_sin * lateral)
        r_cp = jnp.stack([interp1d(air.mach, self.mach, self.x_cp), 0.0, 0.0])
        return force, jnp.cross(r_cp - cg_b, force)


class WindAxisTables(AbstractAerodynamics):
    """Wind-axis coefficients C_L, C_D, C_Y and moments C_l, C_m, C_n vs (alpha, beta, Mach).

    Each table has shape (n_alpha, n_beta, n_mach), trilinear and clamped. Forces: drag along
    -x_wind, side force along +y_wind, lift along -z_wind, where the wind axes are the body
    axes rotated by alpha (about y) and beta (about z). Moments are body-axis coefficients
    about the moment reference point r_ref_b, scaled by span (roll, yaw) and chord (pitch).

    Args:
        alpha, beta: increasing knots [rad]; mach: increasing Mach knots.
        cl, cd, cy, cll, cm, cn: (n_alpha, n_beta, n_mach) coefficient tables [-].
        area, span, chord: reference area [m^2] and lengths [m].
        r_ref: moment reference point [m], body reference coordinates.
    """

    alpha: Float[Array, " na"]
    beta: Float[Array, " nb"]
    mach: Float[Array, " nm"]
    tables: Float[Array, "6 na nb nm"]  # C_L, C_D, C_Y, C_l, C_m, C_n
    area: Float[Array, ""]
    span: Float[Array, ""]
    chord: Float[Array, ""]
    r_ref: Float[Array, "3"]

    def __init__(self, alpha, beta, mach, cl, cd, cy, cll, cm, cn, area, span, chord, r_ref):
        self.alpha = _knots("alpha", alpha, -np.pi, np.pi, "[-pi, pi] rad")
        self.beta = _knots("beta", beta, -np.pi / 2, np.pi / 2, "[-pi/2, pi/2] rad")
        self.mach = _knots("mach", mach, 0.0, np.inf, "[0, inf)")
        shape = (self.alpha.shape[0], self.beta.shape[0], self.mach.shape[0])
        names = ("cl", "cd", "cy", "cll", "cm", "cn")
        self.tables = jnp.stack(
            [_table(n, t, shape) for n, t in zip(names, (cl, cd, cy, cll, cm, cn))]
        )
        check_nonnegative("cd", cd)  # drag, along -v: a negative C_D is thrust
        for name, value in (("area", area), ("span", span), ("chord", chord)):
            check_positive(name, value)
        self.area, self.span, self.chord = (jnp.asarray(x, float) for x in (area, span, chord))
        self.r_ref = _vector("r_ref", r_ref)

    def loads(self, air, cg_b):
        c = _trilinear(
            (air.alpha, air.beta, air.mach), (self.alpha, self.beta, self.mach), self.tables
        )
        ca, sa = jnp.cos(air.alpha), jnp.sin(air.alpha)
        cb, sb = jnp.cos(air.beta), jnp.sin(air.beta)
        # Columns: wind x, y, z axes expressed in body axes (C_bw).
        x_w = jnp.stack([ca * cb, sb, sa * cb])
        y_w = jnp.stack([-ca * sb, cb, -sa * sb])
        z_w = jnp.stack([-sa, 0.0, ca])
        qs = air.qbar * self.area
        force = qs * (-c[1] * x_w + c[2] * y_w - c[0] * z_w)
        lengths = jnp.stack([self.span, self.chord, self.span])
        moment_ref = qs * lengths * c[3:]
        return force, moment_ref + jnp.cross(self.r_ref - cg_b, force)


class CompositeAerodynamics(AbstractAerodynamics):
    """The sum of several models' loads (e.g. `ConstantDrag` + `RateDamping`)."""

    parts: tuple[AbstractAerodynamics, ...]

    def __init__(self, *parts: AbstractAerodynamics):
        if not parts or not all(isinstance(p, AbstractAerodynamics) for p in parts):
            raise ValueError("CompositeAerodynamics needs one or more AbstractAerodynamics parts")
        self.parts = tuple(parts)

    def loads(self, air, cg_b):
        force, moment = jnp.zeros(3), jnp.zeros(3)
        for part in self.parts:
            f, m = part.loads(air, cg_b)
            force, moment = force + f, moment + m
        return force, moment


def _knots(name, knots, lo=-np.inf, hi=np.inf, range_text=""):
    """Increasing knots within [lo, hi] (the angles a flight can reach: a table of angles in
    degrees given where radians are meant ends far outside them)."""
    knots = jnp.asarray(knots, dtype=float)
    check_knots(name, knots)
    if is_concrete(knots):
        k = np.asarray(knots)
        if not (k[0] >= lo and k[-1] <= hi):
            raise ValueError(f"{name} must lie within {range_text}, got {k.tolist()}")
    return knots


def _table(name, table, shape):
    table = jnp.asarray(table, dtype=float)
    if table.shape != shape:
        raise ValueError(f"{name} must have shape {shape} (matching its knots), got {table.shape}")
    check_finite(name, table)
    return table


def _trilinear(x, knots, tables):
    """Trilinear interpolation of tables (k, n0, n1, n2) at x = (x0, x1, x2), clamped."""
    idx, wts = [], []
    for xi, kn in zip(x, knots):
        xc = clamp(xi, kn[0], kn[-1])
        i = jnp.clip(searchsorted(kn, xc, side="right") - 1, 0, kn.shape[0] - 2)
        idx.append(i)
        wts.append((xc - kn[i]) / (kn[i + 1] - kn[i]))
    out = 0.0
    for c0 in (0, 1):
        for c1 in (0, 1):
            for c2 in (0, 1):
                w = (
                    (wts[0] if c0 else 1 - wts[0])
                    * (wts[1] if c1 else 1 - wts[1])
                    * (wts[2] if c2 else 1 - wts[2])
                )
                out = out + w * tables[:, idx[0] + c0, idx[1] + c1, idx[2] + c2]
    return out
