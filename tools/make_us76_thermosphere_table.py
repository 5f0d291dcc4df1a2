"""Generate launchjax/data/us76_thermosphere.npz: the U.S. Standard Atmosphere 1976 above 86 km.

Source: U.S. Standard Atmosphere, 1976, NOAA-S/T 76-1562 / NASA-TM-X-74335, Part 1, sections
1.2-1.4 (the high-altitude model), implemented here from the standard's own equations and
constants (Tables 2, 3, 6, 7 and 9). Not derived from any third-party package: `ussa1976`
0.3.4 was checked against the standard's Table I and found to deviate by up to ~7 % in
pressure/density above 100 km, so it is used neither here nor as a source.

Equations (Z geometric altitude, g = g0 (r0 / (r0 + Z))^2):

- kinetic temperature T(Z): isothermal 86-91 km (T7 = 186.8673 K), elliptical 91-110 km
  (Tc, A, a from continuity of T and dT/dZ at 91 and 110 km; printed rounded as 263.1905 K,
  -76.3232 K, -19.9429 km), linear 110-120 km (12 K/km from
  240 K), exponential 120-1000 km (T = Tinf - (Tinf - T10) exp(-lambda xi),
  xi = (Z - Z10)(r0 + Z10)/(r0 + Z), Tinf = 1000 K, T10 = 360 K, lambda = 0.01875 /km).
- number densities n_i = n_i(86 km) (T7 / T) exp(-I_i), dI_i/dZ = f_i with
  N2:            f = M g / (R* T),  M = M0 (Z <= 100 km), M_N2 above;
  O, O2, Ar, He: f = D/(D+K) g/(R* T) (M_i + M K/D + alpha_i R* T'/g) + v_i/(D+K) below
                 115 km, f = g/(R* T) (M_i + alpha_i R* T'/g) + v_i/(D+K) above, with
                 D = a_i (T/273.15)^b_i / n_bg (n_bg = n_N2 for O, O2; n_N2 + n_O + n_O2 for
                 Ar, He), M = M0 below 100 km and the mean molar mass of that background
                 above, eddy diffusion K = 120 m^2/s below 95 km, 120 exp(1 - 400/(400 -
                 (Z - 95)^2)) m^2/s (Z in km) to 115 km, and the vertical-transport term
                 v_i/(D+K) = Q_i (Z-U_i)^2 exp(-W_i (Z-U_i)^3) (+ q (u-Z)^2 exp(-w (u-Z)^3)
                 for O below 97 km);
  H (150-1000 km): n_H = (T11/T)^(1+alpha) e^(-tau) [n_H(500) + phi int_Z^500
                 (T/T11)^(1+alpha) e^tau / D_H dZ'] with tau = int_500^Z M_H g/(R* T) dZ'
                 (the integral vanishes above 500 km), D_H over the background
                 N2 + O + O2 + Ar + He, zero below 150 km.
- p = k T sum(n_i), rho = sum(n_i M_i) / N_A.

The integrals are solved with scipy.integrate.solve_ivp (DOP853, rtol 1e-12) segment by
segment between the model's breakpoints (86, 91, 95, 97, 100, 110, 115, 120, 150, 500,
1000 km). The table stores, on every interval of a knot grid (0.25 km to 150 km, 0.1 km in
100-110 km where the elliptical temperature bends hardest, 1 km to 500 km, 2.5 km to
1000 km), the end values and one-sided derivatives of ln p and ln rho, so that a cubic
Hermite interpolant reproduces the integration to < 4e-8 and represents the standard's own
derivative jump at 100 km and hydrogen step at 150 km (n_H = 0 below) exactly. Checked
against the standard's Table I: p within 6.1e-5, rho within 3.0e-4 (printed to 4 digits).

Run:  .venv/bin/python tools/make_us76_thermosphere_table.py
"""

from __future__ import annotations

import pathlib

import numpy as np
import scipy
from scipy.integrate import solve_ivp

# --- US76 constants (Part 1, Tables 2, 3, 6, 7, 9; SI with molar masses in kg/mol) ----------
G0, R0, RSTAR, K_B, NA = 9.80665, 6356766.0, 8.31432, 1.380622e-23, 6.022169e23
M0 = 28.9644e-3
SPECIES = ("N2", "O", "O2", "Ar", "He", "H")
MI = np.array([28.0134, 15.9994, 31.9988, 39.948, 4.0026, 1.00797]) * 1e-3
N7 = np.array([1.129794e20, 8.6e16, 3.030898e19, 1.351400e18, 7.5817e14])  # at 86 km [1/m^3]
ALPHA = np.array([0.0, 0.0, 0.0, 0.0, -0.40, -0.25])
A_D = np.array([0.0, 6.986e20, 4.863e20, 4.487e20, 1.700e21, 3.305e21])  # [1/(m s)]
B_D = np.array([0.0, 0.750, 0.750, 0.870, 0.691, 0.500])
Q_V = np.array([0.0, -5.809644e-13, 1.366212e-13, 9.434079e-14, -2.457369e-13])  # [1/m^3]
U_V = np.array([0.0, 56.90311e3, 86e3, 86e3, 86e3])  # [m]
W_V = np.array([0.0, 2.706240e-14, 8.333333e-14, 8.333333e-14, 6.666667e-13])  # [1/m^3]
Q_O2, U_O2, W_O2 = -3.416248e-12, 97e3, 5.008765e-13  # second O term, below 97 km
K7 = 120.0  # eddy diffusion [m^2/s]
PHI = 7.2e11  # vertical flux of H [1/(m^2 s)]
N_H500 = 8.0e10  # H number density at 500 km [1/m^3]
Z7, Z8, Z9, Z10, Z11, Z12 = 86e3, 91e3, 110e3, 120e3, 500e3, 1000e3
T7, T9, T10, TINF = 186.8673, 240.0, 360.0, 1000.0
LK9 = 12e-3  # [K/m], 110-120 km
# Elliptical segment 91-110 km, from its defining conditions (US76 Appendix B: T and dT/dZ
# continuous at 91 and 110 km); the standard prints them rounded as Tc = 263.1905 K,
# A = -76.3232 K, a = -19.9429 km, which leave a 2.7e-4 K step at 110 km.
TC = (LK9 * (Z9 - Z8) * T9 + T7**2 - T9**2) / (LK9 * (Z9 - Z8) + 2.0 * T7 - 2.0 * T9)
A_ELL = T7 - TC
a_ELL = (Z9 - Z8) * A_ELL / np.sqrt(A_ELL**2 - (T9 - TC) ** 2)
LAMBDA = LK9 / (TINF - T10)

BREAKS = np.array([86, 91, 95, 97, 100, 110, 115, 120, 150, 500, 1000]) * 1e3
SPACING = (250.0, 250.0, 250.0, 250.0, 100.0, 250.0, 250.0, 250.0, 1000.0, 2500.0)
"""Knot spacing [m] in each interval between BREAKS (finer where the ellipse bends hardest)."""


def gravity(z):
    return G0 * (R0 / (R0 + z)) ** 2


def temperature(z):
    """Kinetic temperature T [K] and dT/dZ [K/m], US76 86-1000 km (scalar or array)."""
    z = np.asarray(z, dtype=float)
    u = np.clip((z - Z8) / a_ELL, -0.99, 0.0)  # clipped where the ellipse is not used
    root = np.sqrt(1.0 - u * u)
    xi = (z - Z10) * (R0 + Z10) / (R0 + z)
    e = (TINF - T10) * np.exp(-LAMBDA * xi)
    t = np.select(
        [z <= Z8, z <= Z9, z <= Z10], [T7, TC + A_ELL * root, T9 + LK9 * (z - Z9)], TINF - e
    )
    dt = np.select(
        [z <= Z8, z <= Z9, z <= Z10],
        [0.0, -A_ELL * u / (a_ELL * root), LK9],
        LAMBDA * ((R0 + Z10) / (R0 + z)) ** 2 * e,
    )
    return t, dt


def eddy(z, seg_mid):
    if seg_mid < 95e3:
        return K7
    x = (z - 95e3) ** 2
    if seg_mid < 115e3 and x < 4e8:
        return K7 * np.exp(1.0 - 4e8 / (4e8 - x))
    return 0.0


def flux(i, z, seg_mid):
    """Vertical-transport term v_i/(D_i + K) [1/m] of species i (1..4), US76 Table 7."""
    d = z - U_V[i]
    v = Q_V[i] * d * d * np.exp(-W_V[i] * d**3)
    if i == 1 and seg_mid < U_O2:
        d2 = U_O2 - z
        v += Q_O2 * d2 * d2 * np.exp(-W_O2 * d2**3)
    return v


def f_rates(z, integ, seg_mid):
    """dI_i/dZ for N2, O, O2, Ar, He at altitude z given the integrals I (one segment)."""
    t, dt = temperature(z)
    g = gravity(z)
    n = N7 * (T7 / t) * np.exp(-integ)
    below100 = seg_mid < 100e3
    out = np.empty(5)
    out[0] = (M0 if below100 else MI[0]) * g / (RSTAR * t)
    kk = eddy(z, seg_mid)
    for i in range(1, 5):
        nb = n[0] if i <= 2 else n[0] + n[1] + n[2]
        if below100:
            m = M0
        elif i <= 2:
            m = MI[0]
        else:
            m = (n[:3] @ MI[:3]) / nb
        base = MI[i] + ALPHA[i] * RSTAR * dt / g
        if kk > 0.0:
            d = A_D[i] * (t / 273.15) ** B_D[i] / nb
            rate = g / (RSTAR * t) * (d * base + m * kk) / (d + kk)
        else:
            rate = g / (RSTAR * t) * base
        out[i] = rate + flux(i, z, seg_mid)
    return out


def solve_species():
    """Integrate the five diffusing species segment by segment; return per-segment results."""
    integ = np.zeros(5)
    results = []
    for a, b in zip(BREAKS[:-1], BREAKS[1:], strict=True):
        mid = 0.5 * (a + b)
        sol = solve_ivp(
            lambda z, y, mid=mid: f_rates(z, y, mid),
            (a, b),
            integ,
            method="DOP853",
            rtol=1e-12,
            atol=1e-13,
            dense_output=True,
        )
        results.append((a, b, mid, sol))
        integ = sol.y[:, -1]
    return results


def species_at(results, z, side):
    """(n [5], dln n/dz [5]) at z, using the segment left (side=-1) or right (+1) of z."""
    for a, b, mid, sol in results:
        if (a <= z < b) if side > 0 else (a < z <= b):
            integ = sol.sol(z)
            t, dt = temperature(z)
            n = N7 * (T7 / t) * np.exp(-integ)
            dln = -f_rates(z, integ, mid) - dt / t
            return n, dln
    raise ValueError(z)


def hydrogen(results):
    """Callable (z, side) -> (n_H, dln n_H/dz), solving the tau and flux integrals."""

    def tau_rate(z, _):
        return [MI[5] * gravity(z) / (RSTAR * temperature(z)[0])]

    up = solve_ivp(tau_rate, (Z11, Z12), [0.0], "DOP853", rtol=1e-12, atol=1e-14, dense_output=True)

    def down_rate(z, y):  # y = [tau, J], integrated from 500 km downwards
        t, _ = temperature(z)
        n, _ = species_at(results, z, +1 if z < Z11 else -1)
        d_h = A_D[5] * (t / 273.15) ** B_D[5] / n.sum()
        return [
            MI[5] * gravity(z) / (RSTAR * t),
            -((t / T11) ** (1 + ALPHA[5])) * np.exp(y[0]) / d_h,
        ]

    T11 = temperature(Z11)[0]
    down = solve_ivp(
        down_rate, (Z11, 150e3), [0.0, 0.0], "DOP853", rtol=1e-12, atol=1e-14, dense_output=True
    )

    def at(z, side):
        if z < 150e3 or (z == 150e3 and side < 0):
            return 0.0, 0.0
        t, dt = temperature(z)
        if z <= Z11:
            tau, jj = down.sol(z)
            dtau, djj = down_rate(z, [tau, jj])
        else:
            tau, jj = up.sol(z)[0], 0.0
            dtau, djj = tau_rate(z, None)[0], 0.0
        s = N_H500 + PHI * jj  # J = int_z^500 (T/T11)^(1+alpha) e^tau / D_H dz' >= 0
        n_h = (T11 / t) ** (1 + ALPHA[5]) * np.exp(-tau) * s
        dln = -(1 + ALPHA[5]) * dt / t - dtau + PHI * djj / s
        return n_h, dln

    return at


def knots():
    zs = [BREAKS[0]]
    for a, b, step in zip(BREAKS[:-1], BREAKS[1:], SPACING, strict=True):
        m = int(np.ceil((b - a) / step - 1e-9))
        zs.extend(np.linspace(a, b, m + 1)[1:])
    return np.array(zs)


def state(z, side, results, h_at):
    """ln p, dln p/dz, ln rho, dln rho/dz at z (one-sided)."""
    n, dln = species_at(results, z, side)
    nh, dlnh = h_at(z, side)
    n, dln = np.append(n, nh), np.append(dln, dlnh)
    t, dt = temperature(z)
    ntot, mass = n.sum(), n @ MI
    lnp = np.log(K_B * t * ntot)
    dlnp = dt / t + (n @ dln) / ntot
    lnrho = np.log(mass / NA)
    dlnrho = (n * MI) @ dln / mass
    return lnp, dlnp, lnrho, dlnrho


def build_table() -> dict[str, np.ndarray]:
    """The table's arrays: z_knots [m], ln_p and ln_rho (n_intervals, 4), provenance."""
    results = solve_species()
    h_at = hydrogen(results)
    zk = knots()
    left = np.array([state(z, +1, results, h_at) for z in zk[:-1]])
    right = np.array([state(z, -1, results, h_at) for z in zk[1:]])
    provenance = (
        "US Standard Atmosphere 1976 (NOAA-S/T 76-1562) high-altitude model, 86-1000 km, "
        "from the standard's equations by tools/make_us76_thermosphere_table.py "
        f"(numpy {np.__version__}, scipy {scipy.__version__}, solve_ivp DOP853 rtol 1e-12). "
        "Per interval of z_knots [m]: ln p [ln Pa] and ln rho [ln kg/m^3] as "
        "(left value, right value, left derivative, right derivative) [1/m]."
    )
    return {
        "z_knots": zk,
        "ln_p": np.stack([left[:, 0], right[:, 0], left[:, 1], right[:, 1]], axis=1),
        "ln_rho": np.stack([left[:, 2], right[:, 2], left[:, 3], right[:, 3]], axis=1),
        "provenance": np.array(provenance),
    }


def main() -> None:
    table = build_table()
    out = pathlib.Path(__file__).resolve().parents[1] / "launchjax" / "data"
    out.mkdir(exist_ok=True)
    np.savez_compressed(out / "us76_thermosphere.npz", **table)
    print(f"wrote {out / 'us76_thermosphere.npz'}: {table['z_knots'].size} knots")


if __name__ == "__main__":
    main()
