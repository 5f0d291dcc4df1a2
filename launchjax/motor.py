"""Solid rocket motors: RASP `.eng` thrust curves and the thrust / mass-flow model.

RASP `.eng` files (RockSim, ThrustCurve.org, OpenRocket and RocketPy read them): `;` starts a
comment (to the end of the line); the first other line is the header

    name  diameter[mm]  length[mm]  delays  propellant_mass[kg]  total_mass[kg]  manufacturer

(delays e.g. ``5-10-15``, ``0``, or ``P`` for plugged) and each further line one point
``time[s] thrust[N]`` after ignition, times increasing. The (0, 0) point is implied and usually
omitted; `read_eng` puts it back when the first time is > 0 (as RocketPy's reader does).

Model (`SolidMotor`), for the tabulated points (t_k, T_k), t_0 = 0 at ignition (mission time
0) and burnout at t_b = t_{n-1}:

    T(t)     = linear interpolation of the table for 0 <= t <= t_b, 0 otherwise     [N]
    I(t)     = integral_0^t T dt  (piecewise quadratic); I_tot = I(t_b)             [N s]
    c        = I_tot / m_p0             effective exhaust velocity                   [m/s]
    m_dot(t) = -T(t) / c                propellant mass flow                         [kg/s]
    m_p(t)   = m_p0 - I(t) / c          so the propellant is spent exactly at burnout

(RocketPy's `SolidMotor` mass flow). The motor's inert (case, nozzle) mass stays. Every
knot t_k is a slope discontinuity of T and burnout ends the burn (`jump_times` lists them;
`rocket.Rocket` makes burnout a phase boundary). The mounting geometry (nozzle, CG and
inertia of the case and of the propellant) is given in the body reference coordinates of the
rocket the motor is mounted in (body x along the axis towards the nose, [m]); inertias are
(axial, lateral, lateral) principal moments [kg m^2] about the part's own CG; the
propellant's scales with its mass.
"""

from __future__ import annotations

import dataclasses
import os
import pathlib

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
    interp1d,
    is_concrete,
    searchsorted,
)

__all__ = ["EngError", "EngData", "read_eng", "SolidMotor"]


class EngError(ValueError):
    """An invalid `.eng` file: names the source, the line and the field."""


@dataclasses.dataclass(frozen=True)
class EngData:
    """The contents of a RASP `.eng` file, in SI units.

    Attributes:
        name: motor designation (e.g. ``"LJ-M1650"``).
        diameter, length: case diameter and length [m] (the file gives mm).
        delays: ejection delays as written (``"5-10-15"``, ``"P"`` plugged).
        propellant_mass, total_mass: [kg] (total = propellant + case).
        manufacturer: as written.
        times, thrusts: (n,) points [s], [N], starting at (0, thrust at ignition).
        comments: the comment lines, without their `;`.
    """

    name: str
    diameter: float
    length: float
    delays: str
    propellant_mass: float
    total_mass: float
    manufacturer: str
    times: np.ndarray
    thrusts: np.ndarray
    comments: tuple[str, ...] = ()

    @property
    def burn_time(self) -> float:
        """Time of the last point [s] (burnout)."""
        return float(self.times[-1])

    @property
    def total_impulse(self) -> float:
        """Integral of the piecewise-linear thrust [N s] (the trapezoid sum, exact)."""
        t, f = self.times, self.thrusts
        return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))

    @property
    def average_thrust(self) -> float:
        """Total impulse over burn time [N]."""
        return self.total_impulse / self.burn_time


_HEADER = ("name", "diameter_mm", "length_mm", "delays", "propellant_mass_kg", "total_mass_kg")


def read_eng(source: str | os.PathLike) -> EngData:
    """Read a RASP `.eng` thrust curve from a file path or from the file's text.

    A `str` holding a newline is taken as the text itself, anything else as a path. One motor
    per file. Raises `EngError` naming the line and field: a missing header, a field that is
    not a number or not > 0, a total mass below the propellant mass, a data line that is not
    two numbers, a negative time or thrust, times that do not increase, no data points.
    """
    if isinstance(source, str) and "\n" in source:
        text, where = source, "<eng text>"
    else:
        path = pathlib.Path(source)
        where = str(path)
        try:
            text = path.read_text()
        except UnicodeDecodeError as err:
            raise EngError(f"{where}: not a text file ({err})") from err
    header, points, comments = None, [], []
    for number, raw in enumerate(text.splitlines(), start=1):
        line, semicolon, comment = raw.partition(";")
        if semicolon:
            comments.append(comment.strip())
        fields = line.split()
        if not fields:
            continue
        if header is None:
            header = _parse_header(fields, f"{where} line {number}")
        else:
            points.append(_parse_point(fields, f"{where} line {number}", points))
    if header is None:
        raise EngError(f"{where}: missing header line (name diameter length delays ...)")
    if not points:
        raise EngError(f"{where}: no thrust data points after the header")
    if points[0][0] > 0.0:
        points.insert(0, (0.0, 0.0))
    times, thrusts = (np.array(col, dtype=float) for col in zip(*points))
    if times.size < 2:
        raise EngError(f"{where}: needs at least one point after ignition (t > 0)")
    return EngData(**header, times=times, thrusts=thrusts, comments=tuple(comments))


def _parse_header(fields, where) -> dict:
    if len(fields) < 7:
        raise EngError(
            f"{where}: header needs 7 fields (name diameter[mm] length[mm] delays "
            f"propellant_mass[kg] total_mass[kg] manufacturer), got {len(fields)}: "
            f"{' '.join(fields)!r}"
        )
    values = {}
    for index, key in ((1, "diameter_mm"), (2, "length_mm"), (4, "propellant_mass_kg")):
        values[key] = _number(fields[index], f"{where}: header field {key}", positive=True)
    values["total_mass_kg"] = _number(fields[5], f"{where}: header field total_mass_kg")
    if values["total_mass_kg"] < values["propellant_mass_kg"]:
        raise EngError(
            f"{where}: header field total_mass_kg = {values['total_mass_kg']} must be >= "
            f"propellant_mass_kg = {values['propellant_mass_kg']}"
        )
    return dict(
        name=fields[0],
        diameter=values["diameter_mm"] * 1e-3,
        length=values["length_mm"] * 1e-3,
        delays=fields[3],
        propellant_mass=values["propellant_mass_kg"],
        total_mass=values["total_mass_kg"],
        manufacturer=" ".join(fields[6:]),
    )


def _parse_point(fields, where, points) -> tuple[float, float]:
    if len(fields) != 2:
        raise EngError(
            f"{where}: a data point is two numbers 'time[s] thrust[N]', got {' '.join(fields)!r}"
            + (" (a second motor? read_eng reads one per file)" if len(fields) >= 7 else "")
        )
    t = _number(fields[0], f"{where}: time")
    f = _number(fields[1], f"{where}: thrust")
    if t < 0:
        raise EngError(f"{where}: time {t} s must be >= 0")
    if f < 0:
        raise EngError(f"{where}: thrust {f} N must be >= 0")
    if points and not t > points[-1][0]:
        raise EngError(
            f"{where}: time {t} s must be after the previous point's {points[-1][0]} s "
            "(times must increase)"
        )
    return t, f


def _number(text, what, positive=False) -> float:
    try:
        value = float(text)
    except ValueError:
        raise EngError(f"{what} = {text!r} is not a number") from None
    if not np.isfinite(value) or (positive and not value > 0):
        raise EngError(f"{what} = {text!r} must be {'> 0' if positive else 'finite'}")
    return value


def _scalar(name, value, positive=False):
    (check_positive if positive else check_nonnegative)(name, value)
    return jnp.asarray(value, dtype=float)


def _moments(name, value):
    value = jnp.asarray(value, dtype=float)
    check_shape(name, value, (3,))
    check_nonnegative(name, value)
    return value


class SolidMotor(eqx.Module):
    """A solid motor: tabulated thrust, mass flow proportional to thrust (module docstring).

    Args:
        times, thrusts: (n,) thrust curve [s], [N]: times strictly increasing from 0
            (ignition), thrusts >= 0; burnout at the last time.
        propellant_mass: propellant at ignition [kg] (> 0), spent exactly at burnout.
        dry_mass: inert mass of the motor (case, nozzle) [kg] (>= 0), constant.
        nozzle_position: nozzle exit, body x [m] (rail exit and jet damping use it).
        nozzle_radius: nozzle exit radius [m] (jet damping).
        dry_cg, dry_inertia: case CG (body x [m]) and (axial, lateral, lateral) inertia
            about it [kg m^2].
        propellant_cg, propellant_inertia: propellant CG (body x [m], fixed) and its inertia
            about it at ignition [kg m^2]; the inertia scales with the propellant mass.
    """

    times: Float[Array, " n"]
    thrusts: Float[Array, " n"]
    propellant_mass: Float[Array, ""]
    dry_mass: Float[Array, ""]
    nozzle_position: Float[Array, ""]
    nozzle_radius: Float[Array, ""]
    dry_cg: Float[Array, ""]
    dry_inertia: Float[Array, "3"]
    propellant_cg: Float[Array, ""]
    propellant_inertia: Float[Array, "3"]

    def __init__(
        self,
        times: ArrayLike,
        thrusts: ArrayLike,
        propellant_mass: ArrayLike,
        dry_mass: ArrayLike = 0.0,
        *,
        nozzle_position: ArrayLike = 0.0,
        nozzle_radius: ArrayLike = 0.0,
        dry_cg: ArrayLike = 0.0,
        dry_inertia: ArrayLike = (0.0, 0.0, 0.0),
        propellant_cg: ArrayLike = 0.0,
        propellant_inertia: ArrayLike = (0.0, 0.0, 0.0),
    ):
        check_knots("times", times, thrusts, "thrusts")
        check_nonnegative("thrusts", thrusts)
        if np.ndim(thrusts) != 1:
            raise ValueError(f"thrusts must be 1-D, got shape {np.shape(thrusts)}")
        check_nonnegative("times", times)
        self.times = jnp.asarray(times, dtype=float)
        self.thrusts = jnp.asarray(thrusts, dtype=float)
        self.propellant_mass = _scalar("propellant_mass", propellant_mass, positive=True)
        self.dry_mass = _scalar("dry_mass", dry_mass)
        self.nozzle_radius = _scalar("nozzle_radius", nozzle_radius)
        for name, value in (
            ("nozzle_position", nozzle_position),
            ("dry_cg", dry_cg),
            ("propellant_cg", propellant_cg),
        ):
            check_finite(name, value)
        self.nozzle_position = jnp.asarray(nozzle_position, dtype=float)
        self.dry_cg = jnp.asarray(dry_cg, dtype=float)
        self.propellant_cg = jnp.asarray(propellant_cg, dtype=float)
        self.dry_inertia = _moments("dry_inertia", dry_inertia)
        self.propellant_inertia = _moments("propellant_inertia", propellant_inertia)
        if is_concrete((self.times, self.thrusts)) and not float(self.total_impulse) > 0:
            raise ValueError("thrusts must give a total impulse > 0 (all zero)")

    @classmethod
    def from_eng(
        cls,
        source: str | os.PathLike | EngData,
        *,
        propellant_mass: ArrayLike | None = None,
        dry_mass: ArrayLike | None = None,
        **geometry,
    ) -> SolidMotor:
        """A motor from a `.eng` file (path, text or `EngData`); masses default to the file's
        (dry mass = total - propellant). `geometry`: the mounting keywords of `SolidMotor`."""
        eng = source if isinstance(source, EngData) else read_eng(source)
        prop = eng.propellant_mass if propellant_mass is None else propellant_mass
        dry = eng.total_mass - eng.propellant_mass if dry_mass is None else dry_mass
        return cls(eng.times, eng.thrusts, prop, dry, **geometry)

    # --- thrust and mass flow ----------------------------------------------------------

    @property
    def burnout_time(self) -> Array:
        """Burnout time t_b [s] (the last point of the curve)."""
        return self.times[-1]

    @property
    def total_impulse(self) -> Array:
        """I_tot [N s]: the trapezoid sum of the curve (exact for linear interpolation)."""
        return jnp.sum(0.5 * (self.thrusts[1:] + self.thrusts[:-1]) * jnp.diff(self.times))

    @property
    def exhaust_velocity(self) -> Array:
        """c = I_tot / m_p0 [m/s]."""
        return self.total_impulse / self.propellant_mass

    def thrust(self, t: ArrayLike) -> Array:
        """T(t) [N]: the curve interpolated linearly, 0 before ignition and after burnout."""
        t = jnp.asarray(t, dtype=float)
        burning = (t >= self.times[0]) & (t <= self.times[-1])
        return jnp.where(burning, interp1d(t, self.times, self.thrusts), 0.0)

    def mass_flow(self, t: ArrayLike) -> Array:
        """dm/dt = -T(t) / c [kg/s] (<= 0)."""
        return -self.thrust(t) / self.exhaust_velocity

    def impulse(self, t: ArrayLike) -> Array:
        """I(t) = integral_0^t T dt [N s], exact for the piecewise-linear curve."""
        t = jnp.clip(jnp.asarray(t, dtype=float), self.times[0], self.times[-1])
        dt = jnp.diff(self.times)
        cumulative = jnp.concatenate(
            [jnp.zeros(1), jnp.cumsum(0.5 * (self.thrusts[1:] + self.thrusts[:-1]) * dt)]
        )
        k = jnp.clip(searchsorted(self.times, t, side="right") - 1, 0, dt.shape[0] - 1)
        tau = t - self.times[k]
        slope = (self.thrusts[k + 1] - self.thrusts[k]) / dt[k]
        return cumulative[k] + self.thrusts[k] * tau + 0.5 * slope * tau**2

    def propellant_mass_at(self, t: ArrayLike) -> Array:
        """m_p(t) = m_p0 - I(t) / c [kg]."""
        return self.propellant_mass - self.impulse(t) / self.exhaust_velocity

    def jump_times(self) -> Array:
        """Every knot of the curve, ignition and burnout included [s]."""
        return self.times
