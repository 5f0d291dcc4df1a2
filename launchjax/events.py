"""State-triggered flight events, located by diffrax's event handling (root finder in `simulate`).

An event is a scalar condition c(t, y) whose zero crossing marks it (in a chosen direction:
`direction=True` an up-crossing, `False` a down-crossing, `None` either). The condition sees
the state and the `Diagnostics` of the vector field (altitude, air data, loads, ...).
Terminal events end the flight; the others are recorded and the flight goes on. Each event
fires at most once per flight, and its time and state are reported in the `Trajectory`.
Event times are differentiable (implicit function theorem through the root finder).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

__all__ = [
    "AbstractEvent",
    "GroundImpact",
    "Apogee",
    "AltitudeCrossing",
    "ConditionEvent",
    "OrbitInsertion",
    "IncidenceLimit",
    "EventRecord",
]


class AbstractEvent(eqx.Module):
    """A flight event: `condition(t, y, diag)` crosses zero when it happens.

    `on_pad`: whether the event can happen while the vehicle is held on the pad
    (`AbstractVehicle.held`). Those of the vehicle's motion cannot (ground impact, apogee,
    an altitude crossing): there the held vehicle's geodetic altitude and vertical speed are
    round-off (~1e-9 m, ~1e-14 m/s), whose sign changes fired them (a T/W < 1 Falcon 9 at
    45 deg N "hit the ground" 0.085 s after ignition), and `simulate` disarms them while held.
    """

    name: eqx.AbstractVar[str]
    terminal: eqx.AbstractVar[bool]
    direction: eqx.AbstractVar[bool | None]
    on_pad: ClassVar[bool] = True

    @abc.abstractmethod
    def condition(self, t, y, diag):
        """Scalar condition; the event is its zero crossing in `direction`."""


class GroundImpact(AbstractEvent):
    """Geodetic altitude falls through `altitude` [m] (default 0): terminal."""

    on_pad: ClassVar[bool] = False

    altitude: float = 0.0
    name: str = eqx.field(static=True, default="ground_impact")
    terminal: bool = eqx.field(static=True, default=True)
    direction: bool | None = eqx.field(static=True, default=False)

    def condition(self, t, y, diag):
        return diag.altitude - self.altitude


class Apogee(AbstractEvent):
    """The geodetic altitude rate falls through zero (highest point): not terminal."""

    on_pad: ClassVar[bool] = False

    name: str = eqx.field(static=True, default="apogee")
    terminal: bool = eqx.field(static=True, default=False)
    direction: bool | None = eqx.field(static=True, default=False)

    def condition(self, t, y, diag):
        return -(diag.dcm_ni @ diag.v_rel_i)[2]


class AltitudeCrossing(AbstractEvent):
    """The geodetic altitude crosses `altitude` [m] in `direction` (True: climbing)."""

    on_pad: ClassVar[bool] = False

    altitude: float
    name: str = eqx.field(static=True)
    terminal: bool = eqx.field(static=True)
    direction: bool | None = eqx.field(static=True)

    def __init__(self, altitude, name="altitude_crossing", terminal=False, direction=True):
        self.altitude, self.name, self.terminal, self.direction = (
            altitude,
            name,
            terminal,
            direction,
        )

    def condition(self, t, y, diag):
        return diag.altitude - self.altitude


class ConditionEvent(AbstractEvent):
    """A user event: `fn(t, y, diag) -> scalar` crossing zero in `direction`."""

    fn: Callable = eqx.field(static=True)
    name: str = eqx.field(static=True)
    terminal: bool = eqx.field(static=True)
    direction: bool | None = eqx.field(static=True)

    def __init__(self, fn, name="condition", terminal=False, direction=None):
        if not callable(fn):
            raise ValueError(f"fn must be callable, got {fn!r}")
        self.fn, self.name, self.terminal, self.direction = fn, name, terminal, direction

    def condition(self, t, y, diag):
        return jnp.asarray(self.fn(t, y, diag), dtype=float)


class OrbitInsertion(AbstractEvent):
    """Engine cut-off when the orbit's specific energy reaches that of a target orbit.

    The condition (E_target - E) / |E_target|, E = |v_i|^2 / 2 - mu / |r_i| the inertial
    two-body specific energy, falls through zero when the semi-major axis reaches
    `semi_major_axis` [m]: terminal (the burn is cut there, as a guidance cut-off would).
    """

    semi_major_axis: float
    mu: float
    name: str = eqx.field(static=True)
    terminal: bool = eqx.field(static=True)
    direction: bool | None = eqx.field(static=True)

    def __init__(self, semi_major_axis, mu, name="orbit_insertion"):
        self.semi_major_axis, self.mu = semi_major_axis, mu
        self.name, self.terminal, self.direction = name, True, False

    def condition(self, t, y, diag):
        target = -self.mu / (2.0 * self.semi_major_axis)
        energy = 0.5 * jnp.sum(y.v_i**2) - self.mu / jnp.linalg.norm(y.r_i)
        return (target - energy) / jnp.abs(target)


class IncidenceLimit(AbstractEvent):
    """Loss of control: alpha_t exceeds `limit` [rad] at dynamic pressure: terminal.

    The condition limit max(1 - alpha_t / limit, 1 - q-bar / qbar_floor) is continuous in
    time and falls through zero when alpha_t > limit while q-bar > qbar_floor [Pa], whichever
    comes second (below the floor, on the pad and in near-vacuum, alpha_t is ill-defined and
    harmless; before, a large enough alpha_t fired it there too). A flight that starts beyond
    both has no crossing: it is not stopped (a Monte Carlo sample is still flagged, by its
    output times).
    Monte Carlo runs use it to stop a tumbling sample at once instead of integrating it to
    `max_steps` (with `batching="vmap"` its whole chunk would wait for it). `phases` (static)
    limits the check to those flight phases (e.g. the powered ones: a spent stage coasting without
    thrust has no control authority and may tumble harmlessly); None checks every phase.
    """

    limit: float
    qbar_floor: float
    phases: tuple[int, ...] | None = eqx.field(static=True)
    name: str = eqx.field(static=True)
    terminal: bool = eqx.field(static=True)
    direction: bool | None = eqx.field(static=True)

    def __init__(self, limit, qbar_floor=5000.0, phases=None, name="loss_of_control"):
        self.limit, self.qbar_floor = limit, qbar_floor
        self.phases = None if phases is None else tuple(int(p) for p in phases)
        self.name, self.terminal, self.direction = name, True, False

    def condition(self, t, y, diag):
        over_alpha = 1.0 - diag.air.alpha_total / self.limit
        floor = jnp.asarray(self.qbar_floor, dtype=float)
        positive = floor > 0  # (a zero floor: every q-bar counts)
        over_qbar = 1.0 - diag.air.qbar / jnp.where(positive, floor, 1.0)
        value = self.limit * jnp.where(positive, jnp.maximum(over_alpha, over_qbar), over_alpha)
        if self.phases is not None:
            active = jnp.any(jnp.asarray(diag.phase) == jnp.asarray(self.phases))
            value = jnp.where(active, value, self.limit)
        return value


class EventRecord(eqx.Module):
    """Whether an event happened, and its time [s] and state (the final state if it did not)."""

    occurred: jnp.ndarray
    t: jnp.ndarray
    state: object
