"""Physical constants used by launchjax, each with its source.

All values are SI (m, s, kg, K, Pa). Python floats, so they fold into compiled programs as
float64 literals.
"""

# --- WGS 84 (NIMA TR8350.2, 3rd ed., 2000, Table 3.1 and 3.3) -----------------------------
WGS84_A = 6378137.0
"""Semi-major axis (equatorial radius) [m]. NIMA TR8350.2 Table 3.1."""
WGS84_INV_F = 298.257223563
"""Inverse flattening 1/f [-]. NIMA TR8350.2 Table 3.1."""
WGS84_F = 1.0 / WGS84_INV_F
"""Flattening f [-]."""
WGS84_B = WGS84_A * (1.0 - WGS84_F)
"""Semi-minor (polar) axis [m], a (1 - f)."""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""First eccentricity squared e^2 = f (2 - f) [-]."""
WGS84_MU = 3.986004418e14
"""Earth's gravitational parameter GM including the atmosphere [m^3/s^2]. NIMA TR8350.2
Table 3.1. (Seed 000's table prints the mantissa without its exponent.)"""
WGS84_OMEGA = 7.292115e-5
"""Earth's nominal mean angular velocity [rad/s]. NIMA TR8350.2 Table 3.1."""

# --- Zonal harmonics of MATLAB's Aerospace Blockset "Zonal Harmonic Gravity Model" block -----
# (documented defaults of `gravityzonal`, which follow the WGS 84 EGM96 zonal coefficients).
ZONAL_J2 = 1.08262668e-3
"""Second zonal harmonic J2 [-] (MATLAB gravityzonal default)."""
ZONAL_J3 = -2.53265649e-6
"""Third zonal harmonic J3 [-] (MATLAB gravityzonal default)."""
ZONAL_J4 = -1.61962159e-6
"""Fourth zonal harmonic J4 [-] (MATLAB gravityzonal default)."""

# --- NASA NESC 6-DOF check cases (NASA/TM-2015-218675, Appendix A) -------------------------
# The reference simulations fly the WGS 84 values: the TM's 1.407644311e16 ft^3/s^2 is
# 3.986004418e14 m^3/s^2 converted with 3.28084 ft/m (as its 20 925 646.995 ft is a), and the
# references' initial inertial velocity is 7.292115e-5 rad/s x r (not its 4.178073e-3 deg/s).
NESC_MU = 3.986004418e14
"""Gravitational parameter of the NESC check cases [m^3/s^2] (= WGS84_MU; the reference sims'
local gravity, 32.10653595 ft/s^2 at 30 000 ft on the Equator, needs this value)."""
NESC_J2 = 1.08262982e-3
"""J2 of the NESC check cases [-]."""
NESC_OMEGA = 7.292115e-5
"""Earth rate of the NESC check cases [rad/s] (= WGS84_OMEGA, as the reference sims fly it)."""

# --- Standard gravity and the U.S. Standard Atmosphere 1976 (NOAA-S/T 76-1562) -------------
G0 = 9.80665
"""Standard acceleration of gravity [m/s^2] (US76 eq. 17 uses g0' = 9.80665 m^2/(s^2 m'))."""
US76_R_STAR = 8.31432
"""US76 universal gas constant R* [J/(mol K)] (US76 Table 2; note: not CODATA's 8.314462)."""
US76_M0 = 28.9644e-3
"""US76 sea-level mean molar mass of air M0 [kg/mol] (US76 Table 2)."""
US76_R_AIR = US76_R_STAR / US76_M0
"""Specific gas constant of sea-level air R*/M0 [J/(kg K)] (= 287.053)."""
US76_GAMMA = 1.40
"""Ratio of specific heats of air used for the speed of sound (US76 eq. 50)."""
US76_R0 = 6356766.0
"""Effective Earth radius r0 for the geopotential-altitude conversion [m] (US76 eq. 18)."""
US76_P0 = 101325.0
"""Sea-level pressure [Pa] (US76 Table 2)."""
US76_T0 = 288.15
"""Sea-level temperature [K] (US76 Table 2)."""
US76_AVOGADRO = 6.022169e26
"""Avogadro constant as used by US76 [1/kmol] (US76 Table 2)."""

# --- Unit conversions (exact by definition, NIST SP 811) ------------------------------------
FT = 0.3048
"""One international foot [m]."""
DEG = 3.141592653589793 / 180.0
"""One degree [rad]."""
