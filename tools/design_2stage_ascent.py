"""How the falcon9_ft_2stage steering numbers were found: a small search on the real 6DOF.

Free parameters: the first stage's pitch-kick angle and the second stage's linear-tangent
steering (tan_theta0, rate). Objective: a 200 km x 200 km orbit at the engine cut-off (the
`target_orbit_altitude_m` event, when the orbital energy reaches the target's), measured by
the osculating perigee and apogee altitudes (above the equatorial radius) from the inertial
state, with the upper stage's elevation kept within [-15, 45] deg. Nelder-Mead (scipy) over
one jit-compiled flight function; every evaluation is the full closed-loop 6DOF flight.
Prints the best parameters and the orbit (2026-12-13: kick 6.1975 deg, tan_theta0 0.293100,
rate -0.0009150 1/s -> 200.00 km x 200.00 km, 138 flights, 39 s on the 2-core CPU).

    python tools/design_2stage_ascent.py
"""

import dataclasses
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import minimize

from launchjax.cli import builtin_scenarios
from launchjax.constants import WGS84_A, WGS84_MU
from launchjax.scenario import load_scenario

TARGET_M = 200e3


def orbit(r_i, v_i, mu=WGS84_MU):
    """(perigee altitude, apogee altitude) [m] above the equatorial radius."""
    r = jnp.linalg.norm(r_i)
    energy = 0.5 * v_i @ v_i - mu / r
    a = -mu / (2 * energy)
    h = jnp.linalg.norm(jnp.cross(r_i, v_i))
    e = jnp.sqrt(jnp.maximum(1 + 2 * energy * h**2 / mu**2, 0.0))
    return a * (1 - e) - WGS84_A, a * (1 + e) - WGS84_A


def main():
    scenario = load_scenario(builtin_scenarios()["falcon9_ft_2stage"])

    @jax.jit
    def flight(p):
        kick, tan0, rate = p[0], p[1], p[2]
        v = eqx.tree_at(
            lambda v: (
                v.command.guidance.first.kick_angle,
                v.command.guidance.second.tan_theta0,
                v.command.guidance.second.rate,
            ),
            scenario.vehicle,
            (kick, tan0, rate),
        )
        traj = dataclasses.replace(scenario, vehicle=v).simulate(ts=jnp.array([0.0, 540.0]))
        cutoff = traj.events["orbit_insertion"]
        rp, ra = orbit(cutoff.state.r_i, cutoff.state.v_i)
        return jnp.stack([rp, ra, cutoff.occurred])

    def loss(p):
        rp, ra, reached = np.asarray(flight(jnp.asarray(p)))
        if not reached:  # never reached the orbit's energy
            return 1e6
        # Keep the upper-stage attitude physical: elevation within [-15, 45] deg over the burn
        # (otherwise the search finds a nose-down start that kills a lofted climb).
        tan_end = p[1] + p[2] * 374.0
        low, high = np.tan(np.radians(-15.0)), np.tan(np.radians(45.0))
        bounds = sum(max(0.0, low - x) ** 2 + max(0.0, x - high) ** 2 for x in (p[1], tan_end))
        return float(((rp - TARGET_M) / 1e4) ** 2 + ((ra - TARGET_M) / 1e4) ** 2 + 1e3 * bounds)

    # A physical start: the upper stage pitched ~15 deg above the local horizontal, rotating
    # down (the classic linear-tangent shape); Nelder-Mead stays in that basin.
    p0 = np.array([np.radians(4.0), 0.27, -0.0012])
    start = time.perf_counter()
    print("start", p0, np.asarray(flight(jnp.asarray(p0))) / 1e3, "km")
    res = minimize(
        loss,
        p0,
        method="Nelder-Mead",
        options=dict(xatol=1e-6, fatol=1e-6, maxfev=300, initial_simplex=None),
    )
    rp, ra = np.asarray(flight(jnp.asarray(res.x)))[:2] / 1e3
    print(
        f"best kick {np.degrees(res.x[0]):.4f} deg, tan_theta0 {res.x[1]:.6f}, "
        f"rate {res.x[2]:.7f} 1/s -> perigee {rp:.2f} km, apogee {ra:.2f} km "
        f"({res.nfev} flights, {time.perf_counter() - start:.0f} s)"
    )


if __name__ == "__main__":
    main()
