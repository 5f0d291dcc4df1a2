"""Mass properties: centre of mass and inertia tensor as functions of the current mass.

Positions are body-axis coordinates [m] of a point relative to the vehicle's fixed body
reference point (the origin of the structural frame, e.g. the nose tip or the base); the
dynamics' body frame has its origin at the current CG. Inertia tensors [kg m^2] are about the
CG, in body axes.

The rate of change of the inertia tensor is J_dot = (dJ/dm) m_dot, evaluated exactly with
`jax.jvp` of `inertia(m)` (never finite differences), so any smooth law, including tables,
gives the exact J_dot.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from launchjax.numerics import (
    check_finite,
    check_knots,
    check_positive,
    check_shape,
    interp1d,
    is_concrete,
)

__all__ = [
    "AbstractMassProperties",
    "RigidMassProperties",
    "LinearMassProperties",
    "TabulatedMassProperties",
    "inertia_matrix",
]


def inertia_matrix(inertia: ArrayLike, name: str = "inertia") -> Array:
    """A (3, 3) inertia tensor from a (3,) diagonal or a full (3, 3) symmetric tensor."""
    inertia = jnp.asarray(inertia, dtype=float)
    if inertia.shape == (3,):
        check_positive(name, inertia)
        _check_triangle(name, inertia, inertia)
        return jnp.diag(inertia)
    check_shape(name, inertia, (3, 3))
    check_finite(name, inertia)
    if is_concrete(inertia):
        value = np.asarray(inertia)
        if not np.allclose(value, value.T, rtol=1e-12, atol=0.0):
            raise ValueError(f"{name} must be symmetric, got {value.tolist()}")
        principal = np.linalg.eigvalsh(value)
        if not np.all(principal > 0):
            raise ValueError(f"{name} must be positive definite, got {value.tolist()}")
        _check_triangle(name, principal, value)
    return inertia


def _check_triangle(name: str, principal, value) -> None:
    """A body's principal moments obey the triangle inequality (J_1 + J_2 >= J_3: each is a
    sum of two of the mass's second moments, all >= 0); equality is a lamina."""
    if not is_concrete(principal):
        return
    j = np.sort(np.asarray(principal))
    if j[2] > (j[0] + j[1]) * (1 + 1e-9):
        raise ValueError(
            f"{name} is no rigid body's: its largest principal moment {j[2]:.6g} exceeds the "
            f"sum of the other two ({j[0]:.6g} + {j[1]:.6g}), got {np.asarray(value).tolist()}"
        )


class AbstractMassProperties(eqx.Module):
    """Centre of mass and inertia tensor as functions of the current total mass m [kg]."""

    @abc.abstractmethod
    def cg(self, m: Float[ArrayLike, ""]) -> Float[Array, "3"]:
        """CG position [m], body axes, relative to the body reference point."""

    @abc.abstractmethod
    def inertia(self, m: Float[ArrayLike, ""]) -> Float[Array, "3 3"]:
        """Inertia tensor about the CG [kg m^2], body axes."""

    def inertia_rate(self, m: Float[ArrayLike, ""], m_dot: Float[ArrayLike, ""]) -> Array:
        """J_dot = (dJ/dm) m_dot [kg m^2/s], exact (forward-mode derivative of `inertia`)."""
        m = jnp.asarray(m, dtype=float)
        _, j_dot = jax.jvp(self.inertia, (m,), (jnp.asarray(m_dot, dtype=float),))
        return j_dot


class RigidMassProperties(AbstractMassProperties):
    """Constant CG and inertia (a rigid body of fixed mass distribution).

    Args:
        inertia: (3,) principal moments or (3, 3) tensor about the CG [kg m^2], body axes.
        cg: CG position [m] relative to the body reference point (default the origin).
    """

    inertia_b: Float[Array, "3 3"]
    cg_b: Float[Array, "3"]

    def __init__(self, inertia: ArrayLike, cg: ArrayLike = (0.0, 0.0, 0.0)):
        self.inertia_b = inertia_matrix(inertia)
        cg = jnp.asarray(cg, dtype=float)
        check_shape("cg", cg, (3,))
        check_finite("cg", cg)
        self.cg_b = cg

    def cg(self, m):
        return self.cg_b

    def inertia(self, m):
        return self.inertia_b + 0.0 * jnp.asarray(m)


class LinearMassProperties(AbstractMassProperties):
    """CG and inertia linear in mass between an empty and a full state.

    With s = (m - m_empty) / (m_full - m_empty) (propellant fraction, not clipped so the
    derivative stays exact), cg(m) = cg_empty + s (cg_full - cg_empty) and likewise for J.

    Args:
        m_empty, m_full: masses [kg] of the two states, m_full > m_empty > 0.
        cg_empty, cg_full: CG positions [m], body axes, from the body reference point.
        inertia_empty, inertia_full: (3,) or (3, 3) inertia about the respective CG [kg m^2].
    """

    m_empty: Float[Array, ""]
    m_full: Float[Array, ""]
    cg_empty: Float[Array, "3"]
    cg_full: Float[Array, "3"]
    inertia_empty: Float[Array, "3 3"]
    inertia_full: Float[Array, "3 3"]

    def __init__(self, m_empty, m_full, cg_empty, cg_full, inertia_empty, inertia_full):
        check_positive("m_empty", m_empty)
        check_positive("m_full - m_empty", jnp.asarray(m_full) - jnp.asarray(m_empty))
        self.m_empty = jnp.asarray(m_empty, dtype=float)
        self.m_full = jnp.asarray(m_full, dtype=float)
        for name, v in (("cg_empty", cg_empty), ("cg_full", cg_full)):
            check_shape(name, v, (3,))
            check_finite(name, v)
        self.cg_empty = jnp.asarray(cg_empty, dtype=float)
        self.cg_full = jnp.asarray(cg_full, dtype=float)
        self.inertia_empty = inertia_matrix(inertia_empty, "inertia_empty")
        self.inertia_full = inertia_matrix(inertia_full, "inertia_full")

    def _fraction(self, m):
        return (jnp.asarray(m) - self.m_empty) / (self.m_full - self.m_empty)

    def cg(self, m):
        return self.cg_empty + self._fraction(m) * (self.cg_full - self.cg_empty)

    def inertia(self, m):
        return self.inertia_empty + self._fraction(m) * (self.inertia_full - self.inertia_empty)


class TabulatedMassProperties(AbstractMassProperties):
    """CG and inertia tabulated against mass, linear between the rows (clamped outside).

    J_dot = (dJ/dm) m_dot is the slope of the row interval the mass is in (exact for the
    piecewise-linear law; a step in slope at each interior row).

    Args:
        masses: (n,) strictly increasing masses [kg].
        cg: (n, 3) CG positions [m], body reference coordinates.
        inertia: (n, 3) principal moments or (n, 3, 3) tensors about the CG [kg m^2].
    """

    masses: Float[Array, " n"]
    cg_table: Float[Array, "n 3"]
    inertia_table: Float[Array, "n 3 3"]

    def __init__(self, masses, cg, inertia):
        masses = jnp.asarray(masses, dtype=float)
        check_knots("masses", masses)
        check_positive("masses", masses)
        cg = jnp.asarray(cg, dtype=float)
        check_shape("cg", cg, (masses.shape[0], 3))
        check_finite("cg", cg)
        inertia = jnp.asarray(inertia, dtype=float)
        if inertia.shape != (masses.shape[0], 3) and inertia.shape != (masses.shape[0], 3, 3):
            raise ValueError(
                f"inertia must have shape ({masses.shape[0]}, 3) or ({masses.shape[0]}, 3, 3), "
                f"got {inertia.shape}"
            )
        self.masses = masses
        self.cg_table = cg
        self.inertia_table = jnp.stack(
            [inertia_matrix(row, f"inertia[{k}]") for k, row in enumerate(inertia)]
        )

    def cg(self, m):
        return interp1d(m, self.masses, self.cg_table)

    def inertia(self, m):
        return interp1d(m, self.masses, self.inertia_table)
