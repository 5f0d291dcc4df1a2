"""Tests of launchjax.massprops: rigid and linear-in-mass CG and inertia, exact J_dot.

References are closed forms: a linear law's values at its end points and midpoint, and its
exact derivative dJ/dm = (J_full - J_empty) / (m_full - m_empty).
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import launchjax  # noqa: F401  (turns on float64)
from launchjax import massprops as MP

J_FULL = np.array([[4.0e6, 1.0e3, -2.0e3], [1.0e3, 3.0e8, 5.0e2], [-2.0e3, 5.0e2, 3.0e8]])
J_EMPTY = np.diag([5.0e5, 4.0e7, 4.04e7])  # J_1 + J_2 >= J_3, as for any body
M_EMPTY, M_FULL = 25_600.0, 433_100.0
CG_EMPTY = np.array([-30.0, 0.0, 0.01])
CG_FULL = np.array([-22.0, 0.02, 0.0])


@eqx.filter_jit
def _props(model, m, m_dot):
    return model.cg(m), model.inertia(m), model.inertia_rate(m, m_dot)


def _linear():
    return MP.LinearMassProperties(M_EMPTY, M_FULL, CG_EMPTY, CG_FULL, J_EMPTY, J_FULL)


def test_inertia_matrix_from_diagonal_or_tensor():
    np.testing.assert_array_equal(MP.inertia_matrix([1.0, 2.0, 3.0]), np.diag([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(MP.inertia_matrix(J_FULL), J_FULL)


def test_rigid_mass_properties_constant():
    inertia = np.array([[10.0, 0.5, 0.0], [0.5, 20.0, 0.0], [0.0, 0.0, 30.0]])
    cg = np.array([1.0, -2.0, 0.5])
    model = MP.RigidMassProperties(inertia, cg)
    for m, m_dot in ((1.0, 0.0), (500.0, -3.0), (1e6, -250.0)):
        c, j, j_dot = _props(model, m, m_dot)
        np.testing.assert_array_equal(c, cg)
        np.testing.assert_array_equal(j, inertia)
        np.testing.assert_array_equal(j_dot, np.zeros((3, 3)))
    # Default CG at the origin; diagonal input.
    model = MP.RigidMassProperties([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(model.cg(1.0), np.zeros(3))
    np.testing.assert_array_equal(model.inertia(1.0), np.diag([1.0, 2.0, 3.0]))


def test_linear_mass_properties_end_points_and_midpoint():
    model = _linear()
    c, j, _ = _props(model, M_EMPTY, 0.0)
    np.testing.assert_allclose(c, CG_EMPTY, rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(j, J_EMPTY, rtol=1e-15, atol=1e-9)
    c, j, _ = _props(model, M_FULL, 0.0)
    np.testing.assert_allclose(c, CG_FULL, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(j, J_FULL, rtol=1e-14, atol=1e-9)
    c, j, _ = _props(model, 0.5 * (M_EMPTY + M_FULL), 0.0)
    np.testing.assert_allclose(c, 0.5 * (CG_EMPTY + CG_FULL), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(j, 0.5 * (J_EMPTY + J_FULL), rtol=1e-14, atol=1e-9)
    # A quarter of the propellant left.
    m = M_EMPTY + 0.25 * (M_FULL - M_EMPTY)
    np.testing.assert_allclose(
        model.inertia(m), J_EMPTY + 0.25 * (J_FULL - J_EMPTY), rtol=1e-14, atol=1e-9
    )


def test_linear_mass_properties_inertia_rate_exact():
    model = _linear()
    dj_dm = (J_FULL - J_EMPTY) / (M_FULL - M_EMPTY)
    for m, m_dot in ((M_FULL, -2500.0), (0.5 * (M_EMPTY + M_FULL), -1234.5), (M_EMPTY, 0.0)):
        _, _, j_dot = _props(model, m, m_dot)
        np.testing.assert_allclose(j_dot, dj_dm * m_dot, rtol=1e-14, atol=1e-12)
    # Symmetric, like J itself; linear in m_dot.
    _, _, j_dot = _props(model, 1e5, -300.0)
    np.testing.assert_allclose(j_dot, np.asarray(j_dot).T, rtol=1e-15)
    _, _, j_dot2 = _props(model, 1e5, -600.0)
    np.testing.assert_allclose(j_dot2, 2.0 * np.asarray(j_dot), rtol=1e-15)


def test_linear_mass_properties_grad_and_vmap():
    model = _linear()
    ms = jnp.linspace(M_EMPTY, M_FULL, 5)
    cgs = jax.jit(jax.vmap(model.cg))(ms)
    s = (np.asarray(ms) - M_EMPTY) / (M_FULL - M_EMPTY)
    np.testing.assert_allclose(cgs, CG_EMPTY + s[:, None] * (CG_FULL - CG_EMPTY), rtol=1e-14)
    dcg = jax.jit(jax.jacfwd(model.cg))(2e5)
    np.testing.assert_allclose(dcg, (CG_FULL - CG_EMPTY) / (M_FULL - M_EMPTY), rtol=1e-14)
    # Gradient w.r.t. the model's parameters (e.g. for tuning the full-state inertia).
    g = eqx.filter_jit(eqx.filter_grad(lambda mp: mp.inertia(0.5 * (M_EMPTY + M_FULL))[1, 1]))(
        model
    )
    np.testing.assert_allclose(g.inertia_full[1, 1], 0.5, rtol=1e-14)
    np.testing.assert_allclose(g.inertia_empty[1, 1], 0.5, rtol=1e-14)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: MP.RigidMassProperties([1.0, -2.0, 3.0]), "inertia"),
        (lambda: MP.RigidMassProperties([1.0, 2.0]), "inertia"),
        (lambda: MP.RigidMassProperties(np.full((3, 3), np.nan)), "inertia"),
        (lambda: MP.RigidMassProperties([1.0, 2.0, 3.0], cg=[0.0, 0.0]), "cg"),
        (lambda: MP.RigidMassProperties([1.0, 2.0, 3.0], cg=[0.0, np.nan, 0.0]), "cg"),
        (
            lambda: MP.LinearMassProperties(0.0, M_FULL, CG_EMPTY, CG_FULL, J_EMPTY, J_FULL),
            "m_empty",
        ),
        (
            lambda: MP.LinearMassProperties(M_FULL, M_EMPTY, CG_EMPTY, CG_FULL, J_EMPTY, J_FULL),
            "m_full",
        ),
        (
            lambda: MP.LinearMassProperties(M_EMPTY, M_EMPTY, CG_EMPTY, CG_FULL, J_EMPTY, J_FULL),
            "m_full",
        ),
        (
            lambda: MP.LinearMassProperties(M_EMPTY, M_FULL, [0.0, 1.0], CG_FULL, J_EMPTY, J_FULL),
            "cg_empty",
        ),
        (
            lambda: MP.LinearMassProperties(
                M_EMPTY, M_FULL, CG_EMPTY, [np.inf, 0, 0], J_EMPTY, J_FULL
            ),
            "cg_full",
        ),
        (
            lambda: MP.LinearMassProperties(
                M_EMPTY, M_FULL, CG_EMPTY, CG_FULL, [1.0, 0.0, 1.0], J_FULL
            ),
            "inertia_empty",
        ),
        (
            lambda: MP.LinearMassProperties(
                M_EMPTY, M_FULL, CG_EMPTY, CG_FULL, J_EMPTY, np.zeros((2, 3))
            ),
            "inertia_full",
        ),
    ],
)
def test_bad_inputs_raise_naming_argument(make, name):
    with pytest.raises(ValueError, match=rf"^{name}\b"):
        make()


def test_full_inertia_tensor_must_be_symmetric_positive_definite():
    import pytest

    from launchjax.massprops import inertia_matrix

    with pytest.raises(ValueError, match="inertia must be symmetric"):
        inertia_matrix([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="inertia must be positive definite"):
        inertia_matrix([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    tensor = [[2.0, 0.1, 0.0], [0.1, 3.0, 0.0], [0.0, 0.0, 4.0]]
    assert inertia_matrix(tensor).shape == (3, 3)


def test_tabulated_mass_properties_interpolate_and_give_exact_inertia_rate():
    import numpy as np

    from launchjax.massprops import TabulatedMassProperties

    masses = [100.0, 200.0, 400.0]
    cg = [[1.0, 0, 0], [2.0, 0, 0], [2.5, 0, 0]]
    inertia = [[10.0, 20.0, 20.0], [15.0, 40.0, 40.0], [20.0, 90.0, 90.0]]
    props = TabulatedMassProperties(masses, cg, inertia)
    np.testing.assert_allclose(props.cg(150.0), [1.5, 0, 0], rtol=1e-15)
    np.testing.assert_allclose(np.diag(props.inertia(300.0)), [17.5, 65.0, 65.0], rtol=1e-15)
    np.testing.assert_allclose(props.cg(50.0), [1.0, 0, 0])  # clamped below the table
    # J_dot is the slope of the interval times m_dot: (90 - 40)/(400 - 200) * (-3).
    rate = props.inertia_rate(300.0, -3.0)
    np.testing.assert_allclose(np.diag(rate), [-5.0 / 200 * 3, -0.75, -0.75], rtol=1e-14)
    # ... also exactly at the table's ends, the lift-off and burnout masses (before: half
    # the slope there, jnp.clip's derivative at its bounds).
    np.testing.assert_allclose(np.diag(props.inertia_rate(400.0, -3.0)), [-0.075, -0.75, -0.75])
    np.testing.assert_allclose(np.diag(props.inertia_rate(100.0, -3.0)), [-0.15, -0.6, -0.6])


def test_tabulated_mass_properties_reject_bad_tables():
    import pytest

    from launchjax.massprops import TabulatedMassProperties

    with pytest.raises(ValueError, match="masses must be strictly increasing"):
        TabulatedMassProperties([2.0, 1.0], [[0, 0, 0]] * 2, [[1.0, 1.0, 1.0]] * 2)
    with pytest.raises(ValueError, match="cg must have shape"):
        TabulatedMassProperties([1.0, 2.0], [[0, 0, 0]], [[1.0, 1.0, 1.0]] * 2)
    with pytest.raises(ValueError, match=r"inertia\[1\] must be > 0"):
        TabulatedMassProperties([1.0, 2.0], [[0, 0, 0]] * 2, [[1.0, 1.0, 1.0], [1.0, -1.0, 1.0]])


def test_principal_moments_must_obey_the_triangle_inequality():
    """J_1 + J_2 >= J_3 for any mass distribution (each moment is a sum of two of its second
    moments); before, [1, 1, 5] was accepted and flown."""
    from launchjax.massprops import inertia_matrix

    with pytest.raises(ValueError, match=r"^inertia is no rigid body's: .* 5 exceeds .*1 \+ 1"):
        inertia_matrix([1.0, 1.0, 5.0])
    # The same body rotated: its principal moments, not the diagonal, are checked.
    c, s = np.cos(0.3), np.sin(0.3)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="no rigid body's"):
        inertia_matrix(r @ np.diag([1.0, 5.0, 1.0]) @ r.T)
    # A lamina (equality) and a thin rod (one moment near 0) are bodies.
    assert inertia_matrix([1.0, 2.0, 3.0]).shape == (3, 3)
    assert inertia_matrix([1e-6, 10.0, 10.0]).shape == (3, 3)
