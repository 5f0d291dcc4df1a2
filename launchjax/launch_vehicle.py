"""Staged launch vehicles: stages with engines, thrust-vector control and a flight sequence.

A `LaunchVehicle` is a payload on top of a stack of `Stage`s burning bottom first. Each stage
carries the data of the *stack* while it is the active (bottom) stage: mass properties between
ignition and burnout (`LinearMassProperties` by default), aerodynamics, its engines, gimbal
point, actuator and throttle schedule. Positions are body-axis coordinates [m] from the body
reference point (the base of the first stage, x towards the nose).

Flight sequence (phases; `simulate` integrates each as its own diffrax segment):

    0          pad hold: fixed to the rotating Earth, engines running, until thrust > weight
               (a vehicle that never gets there burns out on the pad and stays there)
    1 + 2k     stage k burning, until its propellant is spent (state event: burnout)
    2 + 2k     stage k coasting for `coast_time`, then separation: the stage's dry mass is
               dropped (velocity unchanged, so momentum is continuous) and stage k + 1 ignites.
               The last stage coasts to the end of the flight.

Lift-off is at t0 when thrust already exceeds weight, or when the vehicle starts moving
relative to the Earth (faster than `AT_REST` m/s: an upper stage started from a separation
state is in flight whatever its thrust). Events recorded: `liftoff`,
`burnout_<k>`, `separation_<k>` (k from 1). Engine-out and throttle knots are declared to the
solver as jump times.

Thrust per stage (see `propulsion`): T = n_eff tau (T_vac - p_a A_e) along the gimbal
direction u(pitch, yaw) + misalignment, acting at the gimbal point: M = (r_g - r_cg) x F.
The gimbal (pitch, yaw) pair is an integrated actuator state (`tvc.GimbalActuator`) driven by
the vehicle's `command` (open loop, or a control law); a roll moment comes with it. The
actuator moves only while its stage burns: with the engine off it holds where it was (as
hydraulic TVC powered by the engine's turbopump does, Merlin's among them), and a stage that
separates hands a centred gimbal to the next one. Without thrust the gimbal has no effect on
the flight, and a lag that kept integrating would still bound the solver's step to ~3 x its
time constant through every coast (falcon9_ft: 661 -> 550 steps with the hold).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from launchjax.aero import AbstractAerodynamics
from launchjax.massprops import AbstractMassProperties
from launchjax.numerics import (
    check_finite,
    check_nonnegative,
    check_positive,
    check_shape,
    is_concrete,
)
from launchjax.propulsion import Engine, ThrottleSchedule
from launchjax.tvc import (
    AbstractGimbalCommand,
    GimbalActuator,
    TVCInfo,
    ZeroGimbal,
    thrust_direction_from_pitch_yaw,
)
from launchjax.vehicle import AbstractVehicle, Loads

__all__ = ["Stage", "LaunchVehicle", "PadHold"]

AT_REST = 1e-3
"""Speed [m/s] relative to the Earth below which a vehicle at the start of its flight stands
on the pad (held there until its thrust exceeds its weight); above it, it is in flight."""


class Stage(eqx.Module):
    """One stage, with the data of the stack while it is the active stage.

    Args:
        dry_mass: stage dry mass [kg], dropped at separation.
        propellant_mass: usable propellant [kg]; burnout when it is spent.
        engine: one engine's performance; n_engines: how many (static).
        massprops: CG and inertia of the whole stack (this stage and everything above it)
            between burnout and ignition masses.
        aero: aerodynamics of the stack.
        gimbal_point: gimbal position [m], body reference coordinates.
        actuator: gimbal actuator (limits, lag, rate).
        throttle: throttle schedule over mission time.
        engine_out_time: time [s] at which one engine fails (inf: never).
        coast_time: time [s] between burnout and separation (0: immediately; at 0 the
            flight's derivative w.r.t. it is 0, that of a phase that is skipped: a tuned
            coast time starts above 0).
        misalignment: fixed (pitch, yaw) offset of the thrust line [rad].
    """

    dry_mass: Float[Array, ""]
    propellant_mass: Float[Array, ""]
    engine: Engine
    n_engines: int = eqx.field(static=True)
    massprops: AbstractMassProperties
    aero: AbstractAerodynamics
    gimbal_point: Float[Array, "3"]
    actuator: GimbalActuator
    throttle: ThrottleSchedule
    engine_out_time: Float[Array, ""]
    coast_time: Float[Array, ""]
    misalignment: Float[Array, "2"]

    def __init__(
        self,
        *,
        dry_mass,
        propellant_mass,
        engine: Engine,
        n_engines: int,
        massprops: AbstractMassProperties,
        aero: AbstractAerodynamics,
        gimbal_point=(0.0, 0.0, 0.0),
        actuator: GimbalActuator = GimbalActuator(),
        throttle: ThrottleSchedule = ThrottleSchedule(),
        engine_out_time=jnp.inf,
        coast_time=0.0,
        misalignment=(0.0, 0.0),
    ):
        check_positive("dry_mass", dry_mass)
        check_positive("propellant_mass", propellant_mass)
        if not isinstance(n_engines, int) or n_engines < 1:
            raise ValueError(f"n_engines must be a positive int, got {n_engines!r}")
        check_nonnegative("coast_time", coast_time)
        check_shape("gimbal_point", gimbal_point, (3,))
        check_finite("gimbal_point", gimbal_point)
        check_shape("misalignment", misalignment, (2,))
        check_finite("misalignment", misalignment)
        if is_concrete(misalignment) and not np.all(np.abs(np.asarray(misalignment)) < np.pi / 2):
            # (As the actuator's delta_max: beyond it the thrust line points aft or sideways.)
            raise ValueError(
                f"misalignment must be below pi/2 rad (90 deg) in each angle, got "
                f"{np.asarray(misalignment).tolist()}"
            )
        self.dry_mass = jnp.asarray(dry_mass, dtype=float)
        self.propellant_mass = jnp.asarray(propellant_mass, dtype=float)
        self.engine, self.n_engines = engine, n_engines
        self.massprops, self.aero, self.actuator, self.throttle = (
            massprops,
            aero,
            actuator,
            throttle,
        )
        self.gimbal_point = jnp.asarray(gimbal_point, dtype=float)
        self.engine_out_time = jnp.asarray(engine_out_time, dtype=float)
        self.coast_time = jnp.asarray(coast_time, dtype=float)
        self.misalignment = jnp.asarray(misalignment, dtype=float)

    def burn_time(self) -> Array:
        """Burn time [s] at full throttle with all engines: m_prop / (n m_dot)."""
        return self.propellant_mass / (self.n_engines * self.engine.mass_flow)

    def thrust_magnitude(self, t, pressure, burning) -> tuple[Array, Array]:
        """(thrust [N], mass flow [kg/s] <= 0) at time t and ambient pressure [Pa]."""
        engines = self.n_engines - jnp.where(t >= self.engine_out_time, 1.0, 0.0)
        level = jnp.where(burning, engines * self.throttle(t), 0.0)
        thrust = level * jnp.maximum(self.engine.thrust(pressure), 0.0)
        return thrust, -level * self.engine.mass_flow


class PadHold(eqx.Module):
    """The pad's environment while a `LaunchVehicle` is held on it (phase 0), where it does not
    change: the vehicle moves rigidly with the rotating Earth."""

    pressure: Float[Array, ""]  # ambient pressure [Pa] (the engines' back-pressure)
    up_e: Float[Array, "3"]  # local geodetic up, ECEF (unit)
    need_up: Float[Array, ""]  # (omega x (omega x r) - g) . up [m/s^2]: held, per kg


class LaunchVehicle(AbstractVehicle):
    """A payload on a stack of stages, with gimbal command (see the module docstring).

    Args:
        stages: the stages, bottom first.
        payload_mass: payload [kg] (stays to the end).
        command: gimbal (pitch, yaw) command and roll moment source (default zero).
    """

    stages: tuple[Stage, ...]
    payload_mass: Float[Array, ""]
    command: AbstractGimbalCommand

    def __init__(self, stages, payload_mass, command: AbstractGimbalCommand = ZeroGimbal()):
        stages = tuple(stages)
        if not stages or not all(isinstance(s, Stage) for s in stages):
            raise ValueError("stages must be a non-empty sequence of Stage")
        check_nonnegative("payload_mass", payload_mass)
        if not isinstance(command, AbstractGimbalCommand):
            raise ValueError(f"command must be an AbstractGimbalCommand, got {command!r}")
        self.stages = stages
        self.payload_mass = jnp.asarray(payload_mass, dtype=float)
        self.command = command

    # --- masses --------------------------------------------------------------------------

    def stack_mass(self, k: int) -> Array:
        """Mass [kg] of stage k and everything above it, fully loaded."""
        above = sum(s.dry_mass + s.propellant_mass for s in self.stages[k:])
        return self.payload_mass + above

    def mass0(self):
        return self.stack_mass(0)

    def burnout_mass(self, k: int) -> Array:
        """Stack mass [kg] when stage k's propellant is spent."""
        return self.stack_mass(k) - self.stages[k].propellant_mass

    # --- phases --------------------------------------------------------------------------

    @property
    def n_phases(self) -> int:
        return 1 + 2 * len(self.stages)

    def phase_event_names(self):
        names = ["liftoff"]
        for k in range(1, len(self.stages) + 1):
            names += [f"burnout_{k}", f"separation_{k}"]
        return tuple(names[: self.n_phases - 1])

    def _stage_index(self, phase):
        return jnp.clip((phase - 1) // 2, 0, len(self.stages) - 1)

    def _switch(self, phase, fn):
        branches = [lambda k=k: fn(self.stages[k]) for k in range(len(self.stages))]
        return jax.lax.switch(self._stage_index(phase), branches)

    def held(self, phase):
        return phase == 0

    def _burning(self, phase, m):
        # On the pad the engines run only while the first stage has propellant left: a vehicle
        # that never reaches T/W > 1 burns out on the pad and stays there at its burnout mass.
        on_pad = (phase == 0) & (m > self.burnout_mass(0))
        return on_pad | (phase % 2 == 1)

    def initial_phase(self, t, state, diag):
        # Held on the pad only if it stands still on the Earth (before: a start in flight
        # with T/W < 1 was held to the Earth, moving in a straight line without gravity).
        pad = self.flight_constants(t, state, diag)
        moving = jnp.sum(diag.v_e**2) > AT_REST**2
        return jnp.where(moving | (self._liftoff_margin(t, state, diag, pad) > 0), 1, 0)

    def flight_constants(self, t, state, diag) -> PadHold:
        """The pad's environment at the start of the flight (t, state): what the lift-off
        condition needs. The vehicle can be held on the pad (phase 0) only from the start,
        and while it is it moves rigidly with the rotating Earth, so this does not change."""
        up_e = -diag.dcm_ne[2]  # C_ne's rows are North, East, Down in ECEF
        up_i = diag.dcm_ei.T @ up_e
        r_i = diag.dcm_ei.T @ diag.r_e
        centripetal = jnp.cross(diag.omega_i, jnp.cross(diag.omega_i, r_i))
        return PadHold(
            pressure=diag.atmosphere.pressure,
            up_e=up_e,
            need_up=(centripetal - diag.gravity_i) @ up_i,
        )

    def _liftoff_margin(self, t, state, diag, pad: PadHold):
        """Thrust along local up minus the pad's hold-down need [N] on the pad (phase 0).

        Held to the rotating Earth the vehicle needs the specific force
        omega x (omega x r) - g; the pad lets go when thrust exceeds its upward part
        (weight less the centrifugal relief). The thrust is the first stage's, as `loads`
        gives it in phase 0. The environment is the pad's (`flight_constants`), which does
        not change while the vehicle is held: the condition itself needs only the Earth's
        rotation and the attitude, and no atmosphere, gravity or geodetic position (without
        them the Falcon 9 flight's XLA compile took ~1 s less on the 2-core VM, 2026-12-18).
        """
        m = state.m
        stage = self.stages[0]
        thrust, _ = stage.thrust_magnitude(t, pad.pressure, self._burning(0, m))
        gimbal = state.extra + stage.misalignment
        thrust_b = thrust * thrust_direction_from_pitch_yaw(gimbal[0], gimbal[1])
        up_i = diag.dcm_ei.T @ pad.up_e
        return (diag.dcm_ib @ thrust_b) @ up_i - m * pad.need_up

    def phase_end(self, phase, t, state, diag, t_phase, constants):
        k = self._stage_index(phase)
        burnout = jnp.stack([self.burnout_mass(j) for j in range(len(self.stages))])[k]
        coast = jnp.stack([s.coast_time for s in self.stages])[k]
        last = k == len(self.stages) - 1
        return jnp.where(
            phase == 0,
            -self._liftoff_margin(t, state, diag, constants),
            jnp.where(
                phase % 2 == 1,
                state.m - burnout,
                jnp.where(last, 1.0, t_phase + coast - t),
            ),
        )

    def transition(self, phase, t, state):
        k = self._stage_index(phase)
        dry = jnp.stack([s.dry_mass for s in self.stages])[k]
        coast = jnp.stack([s.coast_time for s in self.stages])[k]
        separate = (phase % 2 == 0) & (phase > 0)
        # A burnout with no coast separates at once (and skips the coast phase).
        separate_now = (phase % 2 == 1) & (coast <= 0) & (k < len(self.stages) - 1)
        drop = separate | separate_now
        next_phase = jnp.where(separate_now, phase + 2, phase + 1)
        state = eqx.tree_at(
            lambda s: (s.m, s.extra),
            state,
            # The next stage's engine starts with its gimbal centred.
            (jnp.where(drop, state.m - dry, state.m), jnp.where(drop, 0.0, state.extra)),
        )
        return next_phase, state

    def jump_times(self):
        times = [jnp.ravel(self.command.jump_times())]
        for s in self.stages:
            # Every knot, the end ones included: past them the throttle is clamped, so
            # the slope changes there too.
            times += [s.throttle.times, jnp.ravel(s.engine_out_time)]
        return jnp.concatenate(times)

    # --- mass properties and loads ---------------------------------------------------------

    def initial_extra(self):
        return jnp.zeros(2)

    def cg(self, m, phase):
        return self._switch(phase, lambda s: s.massprops.cg(m))

    def inertia(self, m, phase):
        return self._switch(phase, lambda s: s.massprops.inertia(m))

    def loads(self, t, state, cond, cg_b, phase):
        burning = self._burning(phase, state.m)

        def stage_loads(stage: Stage):
            thrust, m_dot = stage.thrust_magnitude(t, cond.atmosphere.pressure, burning)
            lever = stage.gimbal_point - cg_b
            info = TVCInfo(
                thrust, lever, stage.massprops.inertia(state.m), stage.actuator.delta_max
            )
            command, roll_moment = self.command(t, state, cond, info)
            gimbal = state.extra + stage.misalignment
            thrust_b = thrust * thrust_direction_from_pitch_yaw(gimbal[0], gimbal[1])
            aero_f, aero_m = stage.aero.loads(cond.air, cg_b)
            return Loads(
                force_b=aero_f + thrust_b,
                moment_b=aero_m + jnp.cross(lever, thrust_b) + jnp.stack([roll_moment, 0, 0]),
                m_dot=m_dot,
                # The actuator moves only while its engine burns (see the module docstring).
                extra_dot=jnp.where(burning, stage.actuator.rate(state.extra, command), 0.0),
                aero_force_b=aero_f,
                aero_moment_b=aero_m,
                thrust_b=thrust_b,
                gimbal=gimbal,
            )

        return self._switch(phase, stage_loads)
