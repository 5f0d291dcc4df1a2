"""Rocket engines with nozzle back-pressure, throttle schedules.

Per engine, with vacuum thrust T_vac [N], mass flow m_dot [kg/s] and nozzle exit area A_e [m^2]:

    T(p_a)   = T_vac - p_a A_e                 (back-pressure correction, p_a ambient [Pa])
    Isp(p_a) = T(p_a) / (m_dot g0)             [s], g0 = 9.80665 m/s^2
    T_sl     = T(p0),  p0 = 101 325 Pa         (sea level, US 1976)

A stage of n engines at throttle tau gives T = n tau (T_vac - p_a A_e) and
m_dot_total = -n tau m_dot. Any two of (thrust, mass flow, Isp), at sea level or in vacuum,
define an engine; a third that disagrees with the other two by more than `rtol` is an error
that shows the numbers (seed 000's Falcon 9 table is exactly that case).
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from launchjax.constants import G0, US76_P0
from launchjax.numerics import (
    check_in_range,
    check_knots,
    check_nonnegative,
    check_positive,
    interp1d,
)

__all__ = ["Engine", "ThrottleSchedule"]


class Engine(eqx.Module):
    """One rocket engine: vacuum thrust [N], mass flow [kg/s], nozzle exit area [m^2]."""

    thrust_vac: Float[Array, ""]
    mass_flow: Float[Array, ""]
    exit_area: Float[Array, ""]

    def __init__(self, thrust_vac: ArrayLike, mass_flow: ArrayLike, exit_area: ArrayLike = 0.0):
        check_positive("thrust_vac", thrust_vac)
        check_positive("mass_flow", mass_flow)
        check_nonnegative("exit_area", exit_area)
        self.thrust_vac = jnp.asarray(thrust_vac, dtype=float)
        self.mass_flow = jnp.asarray(mass_flow, dtype=float)
        self.exit_area = jnp.asarray(exit_area, dtype=float)

    @classmethod
    def from_performance(
        cls,
        *,
        exit_area: float = 0.0,
        thrust_vac: float | None = None,
        thrust_sl: float | None = None,
        mass_flow: float | None = None,
        isp_vac: float | None = None,
        isp_sl: float | None = None,
        rtol: float = 1e-3,
    ) -> Engine:
        """An engine from any two of thrust, mass flow and Isp (sea level or vacuum).

        Sea-level and vacuum values are related by T_vac = T_sl + p0 A_e. Raises ValueError
        showing the numbers when the data are insufficient or inconsistent beyond `rtol`.
        """
        check_nonnegative("exit_area", exit_area)
        dp = US76_P0 * exit_area
        given = {
            k: v
            for k, v in dict(
                thrust_vac=thrust_vac,
                thrust_sl=thrust_sl,
                mass_flow=mass_flow,
                isp_vac=isp_vac,
                isp_sl=isp_sl,
            ).items()
            if v is not None
        }
        for name, value in given.items():
            check_positive(name, value)
        t_vac = (
            thrust_vac
            if thrust_vac is not None
            else (thrust_sl + dp if thrust_sl is not None else None)
        )
        mdot = mass_flow
        if mdot is None and t_vac is not None:
            if isp_vac is not None:
                mdot = t_vac / (isp_vac * G0)
            elif isp_sl is not None:
                mdot = (t_vac - dp) / (isp_sl * G0)
        if t_vac is None and mdot is not None:
            if isp_vac is not None:
                t_vac = isp_vac * G0 * mdot
            elif isp_sl is not None:
                t_vac = isp_sl * G0 * mdot + dp
        if t_vac is None or mdot is None:
            raise ValueError(f"engine needs two of thrust, mass flow and Isp; got {sorted(given)}")
        engine = cls(t_vac, mdot, exit_area)
        derived = dict(
            thrust_vac=t_vac,
            thrust_sl=t_vac - dp,
            mass_flow=mdot,
            isp_vac=t_vac / (mdot * G0),
            isp_sl=(t_vac - dp) / (mdot * G0),
        )
        for name, value in given.items():
            if abs(derived[name] - value) > rtol * abs(value):
                shown = ", ".join(f"{k}={v:.6g}" for k, v in given.items())
                raise ValueError(
                    f"inconsistent engine data ({shown}, exit_area={exit_area}): the others "
                    f"imply {name}={derived[name]:.6g}, {100 * (derived[name] / value - 1):+.2f} %"
                    f" off (tolerance {100 * rtol:.2g} %). Give only two of thrust, mass flow "
                    "and Isp."
                )
        return engine

    def thrust(self, pressure: ArrayLike) -> Array:
        """Thrust [N] at ambient pressure [Pa]: T_vac - p_a A_e."""
        return self.thrust_vac - jnp.asarray(pressure) * self.exit_area

    @property
    def thrust_sl(self) -> Array:
        """Sea-level thrust [N] (p0 = 101 325 Pa)."""
        return self.thrust(US76_P0)

    @property
    def isp_vac(self) -> Array:
        """Vacuum specific impulse [s]."""
        return self.thrust_vac / (self.mass_flow * G0)

    @property
    def isp_sl(self) -> Array:
        """Sea-level specific impulse [s]."""
        return self.thrust_sl / (self.mass_flow * G0)


class ThrottleSchedule(eqx.Module):
    """Throttle tau(t) in [0, 1], piecewise linear over mission time, clamped at the ends.

    Its knots (the end ones too, where the clamping starts) are slope discontinuities of the
    vector field: `simulate` declares them as jump times. Default: full throttle always.
    """

    times: Float[Array, " n"]
    values: Float[Array, " n"]

    def __init__(self, times: ArrayLike = (0.0, 1.0), values: ArrayLike = (1.0, 1.0)):
        times = np.asarray(times, dtype=float)
        values = np.asarray(values, dtype=float)
        check_knots("times", times, values)
        check_in_range("values", values, 0, 1)
        self.times = jnp.asarray(times)
        self.values = jnp.asarray(values)

    def __call__(self, t: ArrayLike) -> Array:
        return interp1d(t, self.times, self.values)
