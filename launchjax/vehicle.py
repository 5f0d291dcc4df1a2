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

from launchjax.aero import AbstractAerodynamics, NoAerodynamics
from launchjax.massprops import RigidMassProperties
from launchjax.numerics import check_positive

__all__ = ["Loads", "AbstractVehicle", "RigidBody"]


class Loads(eqx.Module):
    """Non-gravitational loads on the vehicle at one state, body axes."""

    force_b: Float[Array, "3"]  # total force [N]
    moment_b: Float[Array, "3"]  # total moment about the CG [N m]
    m_dot: Float[Array, ""]  # mass flow [kg/s] (<= 0)
    extra_dot: PyTree  # derivative of the vehicle's extra states
    aero_force_b: Float[Array, "3"]  # aerodynamic part of force_b [N]
    aero_moment_b: Float[Array, "3"]  # aerodynamic part of moment_b [N m]
    thrust_b: Float[Array, "3"]  # propulsive part of force_b [N]
    gimbal: Float[Array, "2"]  # actual (pitch, yaw) gimbal angles [rad] (0 without TVC)


class AbstractVehicle(eqx.Module):
    """A vehicle: mass properties and loads at a state, and its flight sequence.

    The flight sequence is a fixed list of `n_phases` phases (a single one by default).
    Phase p ends when `phase_end(p, ...)` falls through zero (a state event located by the
    solver); `transition` then gives the next phase and applies any jump to the state
    (e.g. the dry mass dropped at separation). `phase_event_names()[p - 1]` names the event
    that enters phase p. `held(p)` phases keep the vehicle fixed to the rotating Earth.
    """

    @abc.abstractmethod
    def cg(self, m, phase) -> Float[Array, "3"]:
        """CG position [m] in body reference coordinates at mass m [kg]."""

    @abc.abstractmethod
    def inertia(self, m, phase) -> Float[Array, "3 3"]:
        """Inertia tensor about the CG [kg m^2], body axes."""

    @abc.abstractmethod
    def loads(self, t, state, cond, cg_b, phase) -> Loads:
        """Non-gravitational loads at time t [s], `state` (a `FlightState`) and the
        environment `cond` (an `environment.Conditions`)."""

    @abc.abstractmethod
    def mass0(self) -> Float[Array, ""]:
        """Mass [kg] at the start of the flight."""

    def inertia_rate(self, m, m_dot, phase) -> Float[Array, "3 3"]:
        """J_dot = (dJ/dm) m_dot [kg m^2/s], exact (forward-mode derivative of `inertia`)."""
        m = jnp.asarray(m, dtype=float)
        tangent = jnp.asarray(m_dot, dtype=float)
        return jax.jvp(lambda mm: self.inertia(mm, phase), (m,), (tangent,))[1]

    def initial_extra(self) -> PyTree:
        """Initial value of the vehicle's extra states (an empty array by default)."""
        return jnp.zeros(0)

    @property
    def n_phases(self) -> int:
        return 1

    def phase_event_names(self) -> tuple[str, ...]:
        return ()

    def initial_phase(self, t, state, diag) -> Array:
        """Phase at the start of the flight (may depend on the state, e.g. T/W > 1)."""
        return jnp.asarray(0)

    def flight_constants(self, t, state, diag) -> PyTree:
        """What `phase_end` needs that is fixed for the whole flight, from its initial time t
        and state (None by default).

        `simulate` computes it once, before the first solve, and passes it to `phase_end`,
        which the solver evaluates at every step and in each root find: a value that cannot
        change (e.g. the pad's environment while the vehicle is held to the rotating Earth,
        which it can be only from the start) is then computed once, and its code is not
        repeated at each place the condition runs (`LaunchVehicle`).
        """
        return None

    def phase_end(self, phase, t, state, diag, t_phase, constants) -> Array:
        """Falls through zero when `phase` ends (t_phase: its start time [s]; constants: what
        `flight_constants` gave at the start of the flight)."""
        return jnp.asarray(1.0)

    def transition(self, phase, t, state):
        """(next phase, state after the jump) at the end of `phase`."""
        return phase, state

    def held(self, phase) -> Array:
        """True while the vehicle is held to the rotating Earth (on the pad)."""
        return jnp.asarray(False)

    def jump_times(self) -> Array:
        """Known times [s] of discontinuities in the loads (declared to the solver)."""
        return jnp.zeros(0)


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

    def mass_properties(self) -> RigidMassProperties:
        return self.massprops

    def mass0(self):
        return self.mass

    def cg(self, m, phase=0):
        return self.massprops.cg(m)

    def inertia(self, m, phase=0):
        return self.massprops.inertia(m)

    def loads(self, t, state, cond, cg_b, phase=0):
        force, moment = self.aero.loads(cond.air, cg_b)
        return Loads(
            force_b=force,
            moment_b=moment,
            m_dot=jnp.zeros(()),
            extra_dot=jax.tree.map(jnp.zeros_like, state.extra),
            aero_force_b=force,
            aero_moment_b=moment,
            thrust_b=jnp.zeros(3),
            gimbal=jnp.zeros(2),
        )
