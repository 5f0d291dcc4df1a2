"""Tests of launchjax.atmosphere against the published US76 tables and two implementations.

References:
- US76: U.S. Standard Atmosphere, 1976, NOAA-S/T 76-1562 / NASA-TM-X-74335. Values below are
  copied from its Table I (geometric altitude, metric units) and from the layer-base
  pressures it lists for the geopotential levels H_b (7 significant figures).
- ussa1976 0.3.4 (Leroy), an implementation of the full 1976 model (test-only). Below 86 km
  it reports the molecular-scale temperature T_M as "t" and uses M0 = 28.964425e-3 kg/mol
  computed from the composition instead of the standard's 28.9644e-3, so its p and rho drift
  by up to 1.1e-5 towards 86 km; above 86 km its number densities deviate from the
  standard's Table I by up to ~7 % (coarse integration grid), which is why the launchjax
  thermosphere table is generated from the standard's equations instead.
- ambiance 1.3.1, ICAO Standard Atmosphere 1993 (= US76 to 80 km geopotential; ICAO uses
  R = 287.05287 and 6-digit base pressures, so agreement is ~1e-5, not 1e-9).
"""

import importlib.util
import pathlib

import ambiance
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import ussa1976

import launchjax  # noqa: F401  (turns on float64)
from launchjax.atmosphere import (
    AbstractAtmosphere,
    AtmosphereState,
    ExponentialAtmosphere,
    USStandardAtmosphere1976,
    Vacuum,
)
from launchjax.constants import G0, US76_M0, US76_P0, US76_R0, US76_R_AIR

FIELDS = ("temperature", "pressure", "density", "speed_of_sound")
US76 = USStandardAtmosphere1976()
US76_JIT = jax.jit(US76)


def geometric(h_geopotential):
    """Geometric altitude [m] of a geopotential altitude [m'] (US76 eq. 18 inverted)."""
    return US76_R0 * h_geopotential / (US76_R0 - h_geopotential)


def rel_err(a, b):
    return np.max(np.abs(np.asarray(a) / np.asarray(b) - 1.0))


# Layer boundaries: geopotential bases (as geometric altitudes), Table 8 start, thermosphere.
BOUNDARIES = [geometric(hb) for hb in (11e3, 20e3, 32e3, 47e3, 51e3, 71e3)] + [
    80e3, 86e3, 91e3, 95e3, 97e3, 100e3, 110e3, 115e3, 120e3, 500e3,
]  # fmt: skip

# US76 Table I: z [km] -> (T [K], p [Pa], rho [kg/m^3]), as printed (5 or 4 digits).
TABLE_I = {
    86: (186.87, 3.7338e-1, 6.958e-6), 90: (186.87, 1.8359e-1, 3.416e-6),
    100: (195.08, 3.2011e-2, 5.604e-7), 110: (240.00, 7.1042e-3, 9.708e-8),
    115: (300.00, 4.0096e-3, 4.289e-8), 120: (360.00, 2.5382e-3, 2.222e-8),
    130: (469.27, 1.2505e-3, 8.152e-9), 140: (559.63, 7.2028e-4, 3.831e-9),
    150: (634.39, 4.5422e-4, 2.076e-9), 160: (696.29, 3.0395e-4, 1.233e-9),
    170: (747.57, 2.1210e-4, 7.815e-10), 180: (790.07, 1.5271e-4, 5.194e-10),
    190: (825.31, 1.1266e-4, 3.581e-10), 200: (854.56, 8.4736e-5, 2.541e-10),
    250: (941.33, 2.4767e-5, 6.073e-11), 300: (976.01, 8.7704e-6, 1.916e-11),
    350: (990.06, 3.4498e-6, 7.014e-12), 400: (995.83, 1.4518e-6, 2.803e-12),
    450: (998.22, 6.4468e-7, 1.184e-12), 500: (999.24, 3.0236e-7, 5.215e-13),
    600: (999.85, 8.2130e-8, 1.137e-13), 700: (999.97, 3.1908e-8, 3.070e-14),
    800: (999.99, 1.7036e-8, 1.136e-14), 900: (1000.0, 1.0873e-8, 5.759e-15),
    1000: (1000.0, 7.5138e-9, 3.561e-15),
}  # fmt: skip

# US76 pressures at the geopotential layer bases H_b [m'] -> p_b [Pa] (T_b in comments).
BASE_PRESSURES = {
    11e3: 22632.06, 20e3: 5474.889, 32e3: 868.0187, 47e3: 110.9063,
    51e3: 66.93887, 71e3: 3.956420, 84852.0: 0.3733836,
}  # fmt: skip

# US76 Table 8: M/M0 at geometric 80.0, 80.5, ..., 86.0 km, as printed.
TABLE_8 = [1.0, 0.999996, 0.999989, 0.999971, 0.999941, 0.999909, 0.999870,
           0.999829, 0.999786, 0.999741, 0.999694, 0.999641, 0.9995788]  # fmt: skip


# --- Published values -------------------------------------------------------------------


def test_sea_level_and_tropopause():
    s = US76(0.0)
    assert float(s.temperature) == pytest.approx(288.15, rel=1e-12)
    assert float(s.pressure) == pytest.approx(101325.0, rel=1e-12)
    assert float(s.density) == pytest.approx(1.225, rel=1e-6)
    assert float(s.speed_of_sound) == pytest.approx(340.294, rel=1e-6)
    assert float(US76(geometric(11e3)).temperature) == pytest.approx(216.65, rel=1e-12)
    assert float(US76(geometric(15e3)).temperature) == pytest.approx(216.65, rel=1e-12)


def test_layer_base_pressures():
    for hb, pb in BASE_PRESSURES.items():
        assert float(US76(geometric(hb)).pressure) == pytest.approx(pb, rel=2e-6), hb


def test_thermosphere_against_table_i():
    """Published US76 Table I values: the non-circular check of the generated table."""
    z = np.array(list(TABLE_I)) * 1e3
    t_ref, p_ref, rho_ref = np.array(list(TABLE_I.values())).T
    s = US76_JIT(z)
    assert rel_err(s.temperature, t_ref) < 3e-5  # printed to 0.01 K
    assert rel_err(s.pressure, p_ref) < 1e-4  # 5 digits; measured max 6e-5
    assert rel_err(s.density, rho_ref) < 5e-4  # 4 digits; measured max 3e-4
    m = s.density * 8.31432 * s.temperature / s.pressure  # mean molar mass [kg/mol]
    assert float(m[2]) == pytest.approx(28.40e-3, abs=6e-6)  # Table I, 100 km
    assert float(m[-1]) == pytest.approx(3.94e-3, abs=6e-6)  # Table I, 1000 km


def test_kinetic_temperature_80_to_86_km_follows_table_8():
    z = np.arange(80e3, 86e3 + 1.0, 500.0)
    ref = ussa1976.compute(z=z, variables=["t"]).t.values  # molecular-scale T_M
    assert rel_err(US76(z).temperature, ref * np.array(TABLE_8)) < 1e-6
    assert float(US76(86e3).temperature) == pytest.approx(186.8673, rel=1e-12)


# --- Independent implementations ---------------------------------------------------------


def test_against_ussa1976_below_86_km():
    z = np.linspace(0.0, 86e3, 600)
    ref = ussa1976.compute(z=z, variables=["t", "p", "rho", "cs"])
    s = US76_JIT(z)
    below80 = z <= 80e3
    assert rel_err(s.temperature[below80], ref.t.values[below80]) < 1e-10
    assert rel_err(s.speed_of_sound, ref.cs.values) < 1e-5
    assert rel_err(s.pressure, ref.p.values) < 1.2e-5  # ussa1976's M0 (see module doc)
    assert rel_err(s.density, ref.rho.values) < 1.2e-5
    # With ussa1976's M0 mapped to the standard's (ln p scales with M0), they agree closely.
    bias = US76_M0 / ussa1976.constants.M0 - 1.0
    p_fix = ref.p.values * (ref.p.values / US76_P0) ** bias
    rho_fix = ref.rho.values * (p_fix / ref.p.values) * (1.0 + bias)
    assert rel_err(s.pressure, p_fix) < 1e-9
    assert rel_err(s.density, rho_fix) < 1e-9


def test_against_ussa1976_above_86_km():
    z = np.linspace(86e3 + 1.0, 1e6, 600)
    ref = ussa1976.compute(z=z, variables=["t", "p", "rho"])
    s = US76_JIT(z)
    assert rel_err(s.temperature, ref.t.values) < 1e-5
    low = z < 95e3  # where ussa1976's integration still matches the standard
    assert rel_err(s.pressure[low], ref.p.values[low]) < 1e-3
    assert rel_err(s.density[low], ref.rho.values[low]) < 1e-3
    # Known: ussa1976 0.3.4 is up to ~7 % off the standard's Table I higher up.
    assert rel_err(s.pressure, ref.p.values) < 0.08
    assert rel_err(s.density, ref.rho.values) < 0.08


def test_against_ambiance_icao():
    z = np.linspace(-5000.0, 81000.0, 600)
    ref = ambiance.Atmosphere(z)
    s = US76_JIT(z)
    t_ok = z <= 80e3  # ICAO has no M/M0 correction above 80 km
    assert rel_err(s.temperature[t_ok], ref.temperature[t_ok]) < 1e-10
    assert rel_err(s.pressure, ref.pressure) < 1e-5
    assert rel_err(s.density, ref.density) < 1e-5
    assert rel_err(s.speed_of_sound, ref.speed_of_sound) < 1e-5


def test_table_regenerates_from_tool():
    path = pathlib.Path(__file__).resolve().parents[1] / "tools"
    spec = importlib.util.spec_from_file_location(
        "make_us76_table", path / "make_us76_thermosphere_table.py"
    )
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    fresh = tool.build_table()
    from launchjax import atmosphere

    np.testing.assert_allclose(fresh["z_knots"], atmosphere._ZK, rtol=0, atol=0)
    np.testing.assert_allclose(fresh["ln_p"], atmosphere._LNP, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fresh["ln_rho"], atmosphere._LNRHO, rtol=1e-10, atol=1e-12)


# --- Smoothness, physics and JAX transformations -----------------------------------------


@pytest.mark.parametrize("zb", BOUNDARIES)
def test_continuity_at_boundaries(zb):
    eps = 1e-6 if zb < 150e3 else 1e-5
    left, right = US76(zb - eps), US76(zb + eps)
    for f in FIELDS:
        assert float(getattr(left, f)) == pytest.approx(float(getattr(right, f)), rel=1e-9), f


def test_hydrostatic_below_86_km():
    """dp/dz = -rho g(z), g = g0 (r0 / (r0 + z))^2: exact for the layer model (via jax.grad)."""
    z = jnp.linspace(-4000.0, 85900.0, 301)
    dpdz = jax.vmap(jax.grad(lambda h: US76(h).pressure))(z)
    g = G0 * (US76_R0 / (US76_R0 + z)) ** 2
    assert rel_err(dpdz, -US76(z).density * g) < 1e-9


def test_gradients_match_finite_differences():
    z = jnp.array([5e3, 30e3, 83.3e3, 93e3, 105e3, 117e3, 300e3, 777e3])
    for f in FIELDS:
        grad = jax.vmap(jax.grad(lambda h, f=f: getattr(US76(h), f)))(z)
        dh = 0.01
        fd = (getattr(US76(z + dh), f) - getattr(US76(z - dh), f)) / (2 * dh)
        scale = np.abs(np.asarray(getattr(US76(z), f))) / 1e4  # per 10 km
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-9 * scale.max())


SPECIAL = [0.0, -1e5, -5000.0, -4999.0, 1e6, 999999.0, 1e7, 150e3] + BOUNDARIES


@pytest.mark.parametrize("model", [US76, ExponentialAtmosphere(), Vacuum()], ids=type)
def test_finite_values_and_gradients(model):
    h = jnp.array(SPECIAL)
    s = jax.jit(lambda x: model(x))(h)
    for f in FIELDS:
        val = getattr(s, f)
        assert val.shape == h.shape and val.dtype == jnp.float64
        assert np.all(np.isfinite(val)), f
        grad = jax.vmap(jax.grad(lambda x, f=f: getattr(model(x), f)))(h)
        assert np.all(np.isfinite(grad)), f


def test_out_of_range_is_clamped():
    lo, hi = US76(-5000.0), US76(1e6)
    for h, ref in [(-1e5, lo), (-5001.0, lo), (1e7, hi), (1.5e6, hi)]:
        s = US76(h)
        for f in FIELDS:
            assert float(getattr(s, f)) == float(getattr(ref, f))
        assert float(jax.grad(lambda x: US76(x).density)(h)) == 0.0
    t_lo = 288.15 + 6.5e-3 * 5000.0 * US76_R0 / (US76_R0 - 5000.0)  # layer 0 at H(-5 km)
    assert float(lo.temperature) == pytest.approx(t_lo, rel=1e-12)
    assert float(US76(-2000.0).pressure) > US76_P0
    assert 0.0 < float(hi.density) < 4e-15


def test_one_altitude_computes_only_its_model_and_agrees_with_the_array_path():
    """A scalar altitude evaluates one of the two models (a `cond`), an array both (a
    `where`): the same values (1e-14) and derivatives (1e-9, round-off), either side of
    86 km and at it."""
    hs = [-5000.0, 0.0, 11e3, 85_999.0, 86e3, 86_001.0, 150e3, 1e6]
    many = US76(jnp.asarray(hs))
    for f in FIELDS:
        grad_many = jax.grad(lambda x, f=f: jnp.sum(getattr(US76(x), f)))(jnp.asarray(hs))
        one = jax.jit(lambda x, f=f: getattr(US76(x), f))  # compiled once, for a scalar
        slope = jax.jit(jax.grad(lambda x, f=f: getattr(US76(x), f)))
        for k, h in enumerate(hs):
            assert float(one(h)) == pytest.approx(float(getattr(many, f)[k]), rel=1e-14)
            grad_one = float(slope(h))
            assert grad_one == pytest.approx(float(grad_many[k]), rel=1e-9, abs=1e-300)
    text = jax.jit(US76).lower(1000.0).as_text()
    assert "stablehlo.case" in text or "mhlo.case" in text  # the scalar path branches


def test_shapes_jit_and_vmap():
    for h in [1000.0, jnp.array([0.0, 5e4]), jnp.full((2, 3), 1.2e5)]:
        s = US76_JIT(h)
        assert isinstance(s, AtmosphereState)
        assert s.pressure.shape == jnp.shape(h)
    grid = jnp.linspace(0.0, 2e5, 7)
    v = jax.vmap(US76)(grid)
    np.testing.assert_allclose(v.density, US76(grid).density, rtol=1e-14)
    assert isinstance(US76, AbstractAtmosphere)


# --- Exponential atmosphere and vacuum ----------------------------------------------------


def test_exponential_atmosphere():
    atm = ExponentialAtmosphere(rho0=1.2, scale_height=7000.0, temperature=250.0)
    s = atm(jnp.array([0.0, 7000.0]))
    np.testing.assert_allclose(s.density, [1.2, 1.2 / np.e], rtol=1e-14)
    np.testing.assert_allclose(s.pressure, s.density * US76_R_AIR * 250.0, rtol=1e-14)
    np.testing.assert_allclose(s.speed_of_sound, np.sqrt(1.4 * US76_R_AIR * 250.0), rtol=1e-14)
    np.testing.assert_allclose(s.temperature, 250.0)
    # Parameters are PyTree leaves: vmap and grad reach them.
    rhos = jax.vmap(lambda hs: ExponentialAtmosphere(scale_height=hs)(1e4).density)(
        jnp.array([7e3, 8e3])
    )
    np.testing.assert_allclose(rhos, 1.225 * np.exp(-1e4 / np.array([7e3, 8e3])), rtol=1e-14)
    d = jax.grad(lambda a: a(1e4).density)(ExponentialAtmosphere())
    assert float(d.scale_height) == pytest.approx(1.225 * np.exp(-1e4 / 8500) * 1e4 / 8500**2)


def test_vacuum():
    s = Vacuum()(jnp.array([0.0, 1e5]))
    for f in ("temperature", "pressure", "density"):
        np.testing.assert_array_equal(getattr(s, f), 0.0)
    np.testing.assert_allclose(s.speed_of_sound, 340.294, rtol=1e-6)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"scale_height": -1.0}, "scale_height"),
        ({"scale_height": 0.0}, "scale_height"),
        ({"rho0": -1.225}, "rho0"),
        ({"temperature": float("nan")}, "temperature"),
        ({"temperature": 0.0}, "temperature"),
    ],
)
def test_bad_parameters_raise(kwargs, name):
    with pytest.raises(ValueError, match=name):
        ExponentialAtmosphere(**kwargs)
