"""Two-body orbit quantities of a cut-off state: elements and the instantaneous impact point.

At engine cut-off GNC reports the orbit for orbital flights and, for sub-orbital ones, the
instantaneous impact point (IIP): where the vehicle would land flying on in vacuum under
point-mass gravity. Both are closed forms of the inertial state (r_i, v_i) and mu:

- elements: h = r x v, e = (v x h) / mu - r / |r|, a = -mu / (2 E) from the specific energy
  E = v^2/2 - mu/r (bound when E < 0), inclination = acos(h_z / |h|), perigee radius
  r_p = p / (1 + e) with p = h^2 / mu, apogee radius 2 a - r_p.
- IIP: by eccentric anomalies, which need no angular momentum (a vertical flight, h -> 0, is
  a conic like any other): e cos E = 1 - r / a, e sin E = r.v / sqrt(mu a). The orbit meets
  the sphere |r| = R descending at e cos E_i = 1 - R / a, e sin E_i < 0; the flight time
  from Kepler's equation, the impact position from the Lagrange coefficients
  f = 1 - a / r (1 - cos dE), g = tof - sqrt(a^3 / mu) (dE - sin dE), and its Earth-fixed
  position rotated by the Earth's rotation over the flight (C_ei(t_impact) r_i).

Written through the true anomaly and p / (1 -+ e), as launchjax had them until 2026-12-24,
both lose a near-vertical state (0 / 0 as h -> 0): 2 km/s straight up from 100 km gave an
apogee of inf and no impact, and with 1 mm/s across it an impact 114 s late.

Everything is traceable and NaN-free: quantities that do not exist (no impact for an orbit
whose perigee clears R, or a hyperbolic one) are returned with `impacts` False and NaN
values selected by `jnp.where` on safe intermediates.
"""

from __future__ import annotations

import jax.numpy as jnp

from launchjax.numerics import safe_atan2, safe_norm, safe_sqrt

__all__ = ["elements", "impact_point"]


def elements(r_i, v_i, mu) -> dict:
    """Orbit of an inertial state: semi-major axis [m] (negative if hyperbolic),
    eccentricity [-], inclination [rad], perigee and apogee radii [m] (apogee inf if
    not bound), specific energy [J/kg]."""
    r = safe_norm(r_i)
    v2 = jnp.sum(v_i**2)
    energy = 0.5 * v2 - mu / r
    h = jnp.cross(r_i, v_i)
    e_vec = jnp.cross(v_i, h) / mu - r_i / r
    e = safe_norm(e_vec)
    a = -mu / (2.0 * energy)
    p = jnp.sum(h**2) / mu
    inclination = safe_atan2(jnp.hypot(h[0], h[1]), h[2])
    r_p = p / (1.0 + e)
    bound = energy < 0.0
    return {
        "semi_major_axis_m": a,
        "eccentricity": e,
        "inclination_rad": inclination,
        "perigee_radius_m": r_p,
        "apogee_radius_m": jnp.where(bound, 2.0 * a - r_p, jnp.inf),
        "energy_j_kg": energy,
    }


def impact_point(r_i, v_i, t, mu, radius, env) -> dict:
    """Vacuum instantaneous impact point of the state (r_i, v_i) at time t [s].

    Args:
        r_i, v_i: inertial position [m] and velocity [m/s].
        t: time of the state [s] (sets the Earth's rotation angle).
        mu: gravitational parameter [m^3/s^2].
        radius: radius of the impact sphere [m] (e.g. the launch site's geocentric radius).
        env: the `Environment` (Earth rotation and shape, for the impact's latitude and
            longitude).

    Returns:
        dict: impacts (bool), time_s (impact time), latitude_rad, longitude_rad (geodetic,
        of the impact point on the sphere), flight_time_s (from t).
    """
    r = safe_norm(r_i)
    energy = 0.5 * jnp.sum(v_i**2) - mu / r
    bound = energy < 0.0
    a = -mu / (2.0 * jnp.where(bound, energy, -1.0))  # (a stand-in where not bound)
    ec0 = 1.0 - r / a  # e cos E0
    es0 = jnp.sum(r_i * v_i) / jnp.sqrt(mu * a)  # e sin E0
    e2 = ec0**2 + es0**2
    eci = 1.0 - radius / a  # e cos E_i on the impact sphere
    impacts = bound & (e2 >= eci**2) & (r >= radius)  # perigee <= R <= apogee, from above
    esi = -safe_sqrt(jnp.where(impacts, e2 - eci**2, 0.0))  # descending: sin E_i < 0
    d_e = jnp.mod(safe_atan2(esi, eci) - safe_atan2(es0, ec0), 2 * jnp.pi)
    time_scale = a * jnp.sqrt(a / mu)  # 1 / mean motion
    tof = time_scale * (d_e - esi + es0)  # Kepler: dM = dE - e sin E_i + e sin E0
    # Lagrange coefficients: the impact position in the plane of r_i and v_i.
    f = 1.0 - a / r * (1.0 - jnp.cos(d_e))
    g = tof - time_scale * (d_e - jnp.sin(d_e))
    r_imp = f * r_i + g * v_i
    u_i = r_imp / safe_norm(r_imp)
    t_imp = t + tof
    r_e = env.dcm_ei(t_imp) @ (radius * u_i)
    lat, lon, _ = env.shape.geodetic(r_e)
    nan = jnp.nan
    return {
        "impacts": impacts,
        "time_s": jnp.where(impacts, t_imp, nan),
        "flight_time_s": jnp.where(impacts, tof, nan),
        "latitude_rad": jnp.where(impacts, lat, nan),
        "longitude_rad": jnp.where(impacts, lon, nan),
    }
