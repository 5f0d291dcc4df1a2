"""Vehicle composition: what a vehicle contributes to the equations of motion.

A vehicle supplies its mass properties (CG and inertia as functions of mass) and, at each
state, the loads on it other than gravity: force F_b [N] and moment about the CG M_b [N m] in
body axes, the mass flow m_dot [kg/s], and the time derivative of any extra states it
integrates (controller or actuator states; an empty array when it has none).

`RigidBody` is a body of constant mass with pluggable aerodynamics (the NESC check-case
vehicles). Launch vehicles with stages and engines build on the same interface.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, PyTree

from launchjax.aero import AbstractAerodynamics, AirData, NoAerodynamics
from launchjax.massprops import AbstractMassProperties, RigidMassProperties
from launchjax.numerics import check_positive

__all__ = ["Loads", "AbstractVehicle", "RigidBody"]


class Loads(eqx.Module):
    """Non-gravitational loads on the vehicle at one state, body axes."""

    force_b: Float[Array, 3]  # total force [N]
    moment_b: Float[Array, 3]  # total moment about the CG [N m]
    m_dot: Float[Array, ""]  # mass flow [kg/s] (<= 0)
    extra_dot: PyTree  # derivative of the vehicle's extra states
    aero_force_b: Float[Array, 3]  # aerodynamic part of force_b [N]
    aero_moment_b: Float[Array, 3]  # aerodynamic part of moment_b [N m]


class AbstractVehicle(eqx.Module):
    """A vehicle: mass properties plus the loads at a state."""

    @abc.abstractmethod
    def mass_properties(self) -> AbstractMassProperties:
        """CG and inertia as functions of mass."""

    @abc.abstractmethod
    def loads(self, t, state, air: AirData, cg_b: Float[Array, 3]) -> Loads:
        """Non-gravitational loads at time t [s] and `state` (a `FlightState`)."""

    def initial_extra(self) -> PyTree:
        """Initial value of the vehicle's extra states (an empty array by default)."""
        return jnp.zeros(0)

    def mass0(self) -> Float[Array, ""]:
        """Mass [kg] at the start of the flight."""
        raise NotImplementedError


class RigidBody(AbstractVehicle):
    """A rigid body of constant mass with aerodynamics.

    Args:
        mass: mass [kg] (> 0).
        inertia: (3,) principal moments or (3, 3) tensor about the CG [kg m^2], body axes.
        aero: aerodynamic model (default none).
        cg: CG position [m] in body reference coordinates (the aerodynamic models'
            reference points are given in the same coordinates).
    """

    mass: Float[Array, ""]
    massprops: RigidMassProperties
    aero: AbstractAerodynamics

    def __init__(self, mass, inertia, aero: AbstractAerodynamics = NoAerodynamics(), cg=(0, 0, 0)):
        check_positive("mass", mass)
        if not isinstance(aero, AbstractAerodynamics):
            raise ValueError(f"aero must be an AbstractAerodynamics, got {type(aero).__name__}")
        self.mass = jnp.asarray(mass, dtype=float)
        self.massprops = RigidMassProperties(inertia, cg)
        self.aero = aero

    def mass_properties(self):
        return self.massprops

    def mass0(self):
        return self.mass

    def loads(self, t, state, air, cg_b):
        force, moment = self.aero.loads(air, cg_b)
        return Loads(
            force_b=force,
            moment_b=moment,
            m_dot=jnp.zeros(()),
            extra_dot=jax.tree.map(jnp.zeros_like, state.extra),
            aero_force_b=force,
            aero_moment_b=moment,
        )
