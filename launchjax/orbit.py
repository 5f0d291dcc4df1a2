"""Two-body orbit quantities of a cut-off state: elements and the instantaneous impact point.

At engine cut-off GNC reports the orbit for orbital flights and, for sub-orbital ones, the
instantaneous impact point (IIP): where the vehicle would land flying on in vacuum under
point-mass gravity. Both are closed forms of the inertial state (r_i, v_i) and mu:

- elements: h = r x v, e = (v x h) / mu - r / |r|, a = 1 / (2/|r| - |v|^2 / mu),
  inclination = acos(h_z / |h|), perigee/apogee radii a (1 -+ e).
- IIP: the conic r(nu) = p / (1 + e cos nu) meets the sphere |r| = R at the descending
  crossing nu_i = 2 pi - acos((p/R - 1) / e); the flight time from Kepler's equation
  (eccentric anomalies), and the impact's Earth-fixed position rotated by the Earth's
  rotation over the flight (C_ei(t_impact) r_i).

Everything is traceable and NaN-free: quantities that do not exist (no impact for an orbit
whose perigee clears R, or a hyperbolic one) are returned with `impacts` False and NaN
values selected by `jnp.where` on safe intermediates.
"""

from __future__ import annotations

import jax.numpy as jnp

from launchjax.numerics import safe_atan2, safe_norm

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
    bound = e < 1.0
    return {
        "semi_major_axis_m": a,
        "eccentricity": e,
        "inclination_rad": inclination,
        "perigee_radius_m": p / (1.0 + e),
        "apogee_radius_m": jnp.where(bound, p / jnp.where(bound, 1.0 - e, 1.0), jnp.inf),
        "energy_j_kg": energy,
    }


def _eccentric_anomaly(nu, e):
    return safe_atan2(jnp.sqrt(1.0 - e**2) * jnp.sin(nu), e + jnp.cos(nu))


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
    h_vec = jnp.cross(r_i, v_i)
    h2 = jnp.sum(h_vec**2)
    e_vec = jnp.cross(v_i, h_vec) / mu - r_i / r
    e = safe_norm(e_vec)
    p = h2 / mu
    x = (p / radius - 1.0) / jnp.where(e > 0, e, 1.0)
    impacts = (e < 1.0) & (e > 0) & (jnp.abs(x) <= 1.0) & (r >= radius)
    e_s = jnp.where(impacts, e, 0.5)
    x_s = jnp.where(impacts, x, 0.0)
    # True anomaly of the state in [0, 2 pi), the impact's on the descending branch.
    # Clipped just inside [-1, 1]: arccos' is then finite (no inf x 0 in gradients).
    edge = 1.0 - 1e-15
    cos_nu0 = jnp.clip((p / r - 1.0) / e_s, -edge, edge)
    nu0 = jnp.where(jnp.sum(r_i * v_i) >= 0, jnp.arccos(cos_nu0), 2 * jnp.pi - jnp.arccos(cos_nu0))
    nu_i = 2 * jnp.pi - jnp.arccos(jnp.clip(x_s, -edge, edge))
    big_e0 = jnp.mod(_eccentric_anomaly(nu0, e_s), 2 * jnp.pi)
    big_ei = jnp.mod(_eccentric_anomaly(nu_i, e_s), 2 * jnp.pi)
    m0 = big_e0 - e_s * jnp.sin(big_e0)
    mi = big_ei - e_s * jnp.sin(big_ei)
    a = p / (1.0 - e_s**2)
    n = jnp.sqrt(mu / a**3)
    tof = jnp.mod(mi - m0, 2 * jnp.pi) / n
    # Impact direction: the state's direction turned by (nu_i - nu0) in the orbit plane.
    u0 = r_i / r
    w = h_vec / jnp.sqrt(jnp.where(h2 > 0, h2, 1.0))
    dnu = nu_i - nu0
    u_i = jnp.cos(dnu) * u0 + jnp.sin(dnu) * jnp.cross(w, u0)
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
