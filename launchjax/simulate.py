"""`simulate`: integrate one flight with diffrax; pure, so jit/vmap/grad compose with it.

The solve is a fixed number of diffrax segments run by `lax.scan` (one per phase and
non-terminal event, and a spare): each segment integrates until any not-yet-fired event occurs
or t1 is reached, the event's time and state are recorded, and the next segment continues from
there (when two conditions crossed in the segment's last step, the earlier is found by flying
the segment again: `simulate`; a condition is taken to have crossed when its values at the
segment's two ends make the change of sign diffrax fires on, so one that was below zero at the
start, rose and fell back within the segment is not caught, nor one that starts at exactly
zero and falls). A terminal
event (or a solver failure) ends the flight; the remaining segments are empty. Output times
`ts` are saved from whichever segment covers them; times after a terminal event are marked
invalid in `Trajectory.valid` and hold the final state.

Error control is absolute, per state component, in physical units (`Tolerance`): a step is
accepted when the RMS over all components of (local error / tolerance) is below 1, so the
ECI position (~6.4e6 m) is controlled in metres, not relative to its magnitude.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import inspect
import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from launchjax import programs
from launchjax.constants import WGS84_A
from launchjax.dynamics import DiagnosticsView, FlightState, vector_field
from launchjax.environment import Environment
from launchjax.events import AbstractEvent, EventRecord, GroundImpact
from launchjax.numerics import (
    check_finite,
    check_option,
    check_positive,
    is_concrete,
    require_x64,
)
from launchjax.trajectory import FlightStatus, Trajectory
from launchjax.vehicle import AbstractVehicle

__all__ = ["simulate", "Tolerance", "SOLVERS", "MAX_STEPS", "ReplayAdjoint"]


class _Solvers(Mapping):
    """Solver name -> diffrax solver class; diffrax is imported at the first lookup."""

    _classes = {
        "tsit5": "Tsit5",
        "dopri5": "Dopri5",
        "dopri8": "Dopri8",
        "bosh3": "Bosh3",
        "heun": "Heun",
        "euler": "Euler",
    }

    def __getitem__(self, name: str):
        class_name = self._classes[name]
        import diffrax  # imported at first use (why: `launchjax._solve`)

        return getattr(diffrax, class_name)

    def __iter__(self) -> Iterator[str]:
        return iter(self._classes)

    def __len__(self) -> int:
        return len(self._classes)

    def __repr__(self) -> str:
        return f"SOLVERS{tuple(self._classes)}"


SOLVERS = _Solvers()
"""Solver names accepted by `simulate` (Euler and Heun only with a fixed step `dt`), each
mapped to its diffrax class."""

STEP_CONTROLS = {"integral": (0.0, 1.0), "pi": (0.4, 0.3)}
"""`simulate`'s step-size controls by name: diffrax `PIDController`'s (pcoeff, icoeff).

"integral" (the default, diffrax's own): the next step from the last step's error alone,
h_new = h (1 / err)^(1/k) (err the step's scaled error estimate, k the order of that
estimate, times a safety factor 0.9). "pi": Gustafsson's proportional-integral control,
h_new = h (1 / err)^(0.7/k) err_prev^(0.4/k) (Hairer and Wanner, Solving ODEs II, section
IV.2), which also weighs how the error changed since the last step.
Where the steps are bounded by the method's stability rather than its accuracy (a fast
eigenvalue of a closed loop, e.g. an actuator lag under an attitude law: the Falcon 9 burn's
-6.6 /s), integral control cycles: a step grows past the stability limit, its error jumps,
it is rejected, the next is too short. PI control settles near the limit. Measured
(falcon9_ft campaign, 64 samples, Tsit5, 2-core VM, 2026-12-25): at 3e4 x the default
tolerances 377 steps a flight on average against integral control's 449 at the campaign's
earlier 1000 x, for a cut-off altitude 3.6 against 2.2 cm (medians) from a 10 x reference;
at 1000 x, where accuracy bounds part of the flight, PI control took 9 % more steps than
integral control (490 against 449), so it is not the default."""


class ReplayAdjoint(eqx.Module):
    """Reverse mode through the solver's accepted steps, replayed backwards from their saved
    stages (`simulate(..., adjoint=ReplayAdjoint())`; `launchjax._replay`).

    The forward pass is the flight's own solve, which also keeps each accepted step's dense
    output (its start state and stage increments). The backward pass transposes those steps
    alone, last to first, one stage at a time: nothing of the rejected steps, the error
    control, the event checks or the saving, which diffrax's checkpointed adjoint recomputes
    and transposes at every step. The gradient is the same to round-off (the steps' times
    have no derivative either way; w.r.t. t1 it is the flow's, f(t1, y(t1)), where diffrax
    differentiates the last step cut to end there: equal to that step's error). Memory:
    max_steps x (stages + 2) x states x 8 bytes per segment of the flight (Tsit5, a launch
    vehicle's 16 states: 1.2 kB per step), so it suits a tight `max_steps`, as tuning has
    (`launchjax.tuning.Tuner` uses it for reverse mode).
    Reverse mode only: forward mode (jvp, jacfwd) takes `diffrax.ForwardMode()`.
    """


class Tolerance(eqx.Module):
    """Absolute local-error tolerances per state component, in physical units.

    Args:
        position: ECI position [m]. velocity: inertial velocity [m/s].
        attitude: quaternion components [-]. rate: body rates [rad/s]. mass: [kg].
        extra: the vehicle's extra states (their own units).
    """

    position: float = 1e-4
    velocity: float = 1e-7
    attitude: float = 1e-9
    rate: float = 1e-9
    mass: float = 1e-6
    extra: float = 1e-8

    def scaled(self, factor: float) -> Tolerance:
        """All tolerances multiplied by `factor` (looser > 1, tighter < 1)."""
        return jax.tree.map(lambda x: x * factor, self)

    def norm(self, err: FlightState):
        """RMS of the component errors divided by their tolerances."""
        scaled = FlightState(
            r_i=err.r_i / self.position,
            v_i=err.v_i / self.velocity,
            q_ib=err.q_ib / self.attitude,
            w_b=err.w_b / self.rate,
            m=err.m / self.mass,
            extra=jax.tree.map(lambda e: e / self.extra, err.extra),
        )
        import optimistix as optx  # lazily, as diffrax (`launchjax._solve`)

        return optx.rms_norm(scaled)


MAX_STEPS = 100_000_000
"""The largest `max_steps` (per segment): a flight that long takes minutes per segment; and
diffrax's step counter overflowed on a value near 2**63 (an OverflowError from its loop)."""


def _validate(y0, *, t0, t1, ts, solver, step_control, dt, dt0, max_steps, events, jump_ts, **_):
    """Raise ValueError, naming the argument, for options `simulate` cannot fly (those of
    them that are concrete)."""
    check_option("solver", solver, set(SOLVERS))
    check_option("step_control", step_control, set(STEP_CONTROLS))
    if dt is not None and step_control != "integral":
        raise ValueError(f"step_control={step_control!r} needs adaptive stepping: give dt=None")
    if solver in ("euler", "heun") and dt is None:
        raise ValueError(f"solver={solver!r} has no error estimate: give a fixed step dt")
    if not isinstance(max_steps, int) or not 1 <= max_steps <= MAX_STEPS:
        raise ValueError(f"max_steps must be an int in [1, {MAX_STEPS}], got {max_steps!r}")
    for name, value in (("t0", t0), ("t1", t1), ("dt", dt), ("dt0", dt0)):
        if value is not None:
            check_finite(name, value)
    if dt0 is not None and is_concrete(dt0) and not float(dt0) > 0:
        raise ValueError(f"dt0 must be > 0, got {dt0}")
    if is_concrete((t0, t1)) and not float(t1) > float(t0):
        raise ValueError(f"t1 must be > t0, got t0={t0}, t1={t1}")
    if dt is not None and is_concrete(dt) and not float(dt) > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    if dt is not None and jump_ts is not None:
        raise ValueError("jump_ts needs adaptive stepping: give dt=None, or no jump_ts")
    if is_concrete((ts, t0, t1)) and ts is not None:
        ts_np = np.asarray(ts)
        if ts_np.ndim != 1 or ts_np.size == 0:
            raise ValueError(f"ts must be a non-empty 1-D array of times, got shape {ts_np.shape}")
        check_finite("ts", ts_np)
        if np.any(np.diff(ts_np) < 0) or ts_np[0] < float(t0) or ts_np[-1] > float(t1):
            raise ValueError(f"ts must be non-decreasing within [t0, t1] = [{t0}, {t1}]")
    names = [e.name for e in events]
    if not all(isinstance(e, AbstractEvent) for e in events):
        raise ValueError("events must be AbstractEvent instances")
    if len(set(names)) != len(names):
        raise ValueError(f"event names must be unique, got {names}")
    for name, leaf in zip(("r_i", "v_i", "q_ib", "w_b"), (y0.r_i, y0.v_i, y0.q_ib, y0.w_b)):
        check_finite(f"y0.{name}", leaf)
    check_positive("y0.m", y0.m)  # (a mass <= 0 flew, its accelerations reversed)
    for path, leaf in jax.tree_util.tree_leaves_with_path(y0.extra):
        check_finite(f"y0.extra{jax.tree_util.keystr(path)}", leaf)


def simulate(
    vehicle: AbstractVehicle,
    env: Environment,
    y0: FlightState,
    *,
    t1,
    t0=0.0,
    ts=None,
    events: Sequence[AbstractEvent] = (GroundImpact(),),
    solver: str = "tsit5",
    tolerance: Tolerance = Tolerance(),
    step_control: str = "integral",
    dt=None,
    dt0=None,
    max_steps: int = 16384,
    jump_ts=None,
    adjoint=None,
) -> Trajectory:
    """Integrate a flight from (t0, y0) to t1 or a terminal event.

    Args:
        vehicle: the vehicle (mass properties and loads).
        env: the environment (Earth, gravity, atmosphere, wind).
        y0: initial `FlightState` (see `initial_state`).
        t1, t0: final and initial times [s].
        ts: output times [s], non-decreasing within [t0, t1] (default 201 equally spaced).
        events: events to detect; terminal ones end the flight (default: ground impact).
        solver: one of `SOLVERS`.
        tolerance: per-component absolute error tolerances (adaptive stepping).
        step_control: how adaptive steps are sized from the error estimates, one of
            `STEP_CONTROLS`: "integral" (default) or "pi", proportional-integral control,
            for flights whose steps the solver's stability bounds (a fast closed loop) at
            loose tolerances (see `STEP_CONTROLS`).
        dt: fixed step [s]; when given, no adaptive step control, and steps are not shortened
            to land on jump times (the vehicle's, e.g. throttle knots, or `jump_ts`): a
            discontinuity inside a step is integrated across, at the step's accuracy.
        dt0: initial step for adaptive stepping (default: chosen by diffrax).
        max_steps: maximum steps per segment; reaching it gives status `max_steps`.
        jump_ts: known discontinuity times of the vector field [s] (stepped to exactly;
            the step after one cut short to land there resumes the step size the error
            control asked for, `launchjax._solve.Resuming`); only with adaptive stepping
            (no `dt`).
        adjoint: how derivatives go through the solve: a diffrax adjoint (default (None):
            `diffrax.RecursiveCheckpointAdjoint()`; `diffrax.ForwardMode()` for forward mode,
            jvp/jacfwd), or `ReplayAdjoint()` (reverse mode, faster where max_steps is tight).

    Returns:
        A `Trajectory` with saved states, events, status and step counts.

    Called with concrete values (not inside `jit`, `vmap` or `grad`), the flight is one
    compiled program (`eqx.filter_jit`), compiled at the first call of each structure and
    reused by later calls of that structure: arrays are traced (the built-in models hold
    their numbers as arrays), while Python numbers (`t1`, `dt`, a field of a model of your
    own) and the options are part of the structure, so sweep such a value as a `jnp` array
    to fly it without compiling again. (Before, every call traced the flight again: the
    launch-vehicle tests' pad flight took 2.1-2.4 s a call with the compilation cache on,
    against 4-5 ms now.) Inside a transformation the flight is traced into the caller's
    program.
    """
    require_x64()
    options = dict(
        t1=t1,
        t0=t0,
        ts=ts,
        events=tuple(events),
        solver=solver,
        tolerance=tolerance,
        step_control=step_control,
        dt=dt,
        dt0=dt0,
        max_steps=max_steps,
        jump_ts=jump_ts,
        adjoint=adjoint,
    )
    _validate(y0, **options)
    if is_concrete((vehicle, env, y0, options)):
        return with_models(_flight_jit(vehicle, env, y0, **options), vehicle, env)
    return _integrate(vehicle, env, y0, **options)


def _flight(vehicle, env, y0, **options) -> Trajectory:
    """`simulate` (its options checked, the defaults filled in, then traced), less the models
    in its result (`with_models` puts them back): what `simulate` and `Scenario.simulate`
    compile.

    Every output of a compiled program is a new array, each with its cost per call, and the
    models' would only be copies of the inputs: 48 of the Falcon 9 flight's 98 outputs
    (without them its call took 10.4 against 11.1 ms, NESC case 06's 1.6 against 1.8 ms;
    medians of 101 on the 2-core VM, 2026-12-14).
    """
    options = _checked_options(vehicle, env, y0, **options)
    traj = _integrate(vehicle, env, y0, **options)
    return dataclasses.replace(traj, vehicle=None, env=None)


_flight_jit = eqx.filter_jit(_flight)
"""`_flight` compiled once per structure (arrays traced; numbers and options static)."""


def _checked_options(vehicle, env, y0, **options) -> dict:
    """`simulate`'s options with its defaults filled in, checked (`_validate`)."""
    bound = inspect.signature(simulate).bind(vehicle, env, y0, **options)
    bound.apply_defaults()
    options = {k: v for k, v in bound.arguments.items() if k not in ("vehicle", "env", "y0")}
    options["events"] = tuple(options["events"])
    _validate(y0, **options)
    return options


def simulate_stored(
    vehicle: AbstractVehicle, env: Environment, y0: FlightState, **options
) -> Trajectory:
    """`simulate`, its program kept in the program store while the compilation cache is on
    (`launchjax.programs`): a later process flying the same structure loads it instead of
    tracing. What `Scenario.simulate` and `launchjax run` fly.

    The options are checked here, on the host, at every call: a program loaded from the store
    (or reused by a later call of the same structure) is not traced, so the check inside
    `_flight` would not run, and arrays (output times, say) of the right shape but wrong
    values would fly (decreasing output times gave infinite states and status ok).
    """
    require_x64()
    _checked_options(vehicle, env, y0, **options)
    traj = programs.call("simulate", _flight, _flight_jit, vehicle, env, y0, **options)
    return with_models(traj, vehicle, env)


def with_models(traj: Trajectory, vehicle, env) -> Trajectory:
    """`traj` with its `vehicle` and `env` fields set, a shallow copy.

    Not `dataclasses.replace` or `eqx.tree_at`: an equinox Module's constructor flattens
    the whole new trajectory (models included) to check it, and `tree_at` flattens and
    rebuilds it; the copy sets two fields of a trajectory that was built already. Per call,
    Falcon 9: 0.26-0.43 ms (`replace`; `tree_at` more) against 0.016 ms (2026-12-18).
    """
    out = copy.copy(traj)
    object.__setattr__(out, "vehicle", vehicle)  # a frozen dataclass's fields, set once
    object.__setattr__(out, "env", env)
    return out


def _integrate(
    vehicle,
    env,
    y0,
    *,
    t1,
    t0,
    ts,
    events,
    solver,
    tolerance,
    step_control,
    dt,
    dt0,
    max_steps,
    jump_ts,
    adjoint,
) -> Trajectory:
    """The flight (`simulate`), its arguments checked."""
    # diffrax and the parts of the solve made of its classes are imported at the first call,
    # not with launchjax (why: `launchjax._solve`).
    import diffrax

    from launchjax import _solve as solve

    replay = isinstance(adjoint, ReplayAdjoint)
    if replay:
        from launchjax import _replay
    elif adjoint is None:
        adjoint = diffrax.RecursiveCheckpointAdjoint()
    t0 = jnp.asarray(t0, dtype=float)
    t1 = jnp.asarray(t1, dtype=float)
    ts = jnp.linspace(t0, t1, 201) if ts is None else jnp.asarray(ts, dtype=float)

    flat = _Flat.of(y0)
    if dt is None:
        pcoeff, icoeff = STEP_CONTROLS[step_control]
        controller = solve.Resuming(
            diffrax.PIDController(
                rtol=0.0, atol=1.0, pcoeff=pcoeff, icoeff=icoeff, norm=_FlatNorm(tolerance, flat)
            )
        )
        jumps = [jnp.ravel(vehicle.jump_times())]
        if jump_ts is not None:
            jumps.append(jnp.ravel(jnp.asarray(jump_ts, dtype=float)))
        # Jump times only place step boundaries, on which the exact solution does not depend:
        # their gradient is stopped. (Through diffrax's step-size chain a gradient on a jump
        # time would move every later step and give wrong derivatives, e.g. d(altitude at
        # burnout)/d(kick time) of -3.6e5 m/s against +6.0e3 by finite differences; the
        # dependence on such times is carried by the vector field itself.)
        jumps = jax.lax.stop_gradient(jnp.concatenate(jumps))
        if jumps.shape[0]:
            # Times outside (t0, t1) (e.g. an engine-out at +inf) are moved past t1.
            jumps = jnp.where((jumps > t0) & (jumps < t1), jumps, t1 + 1.0)
            controller = solve.SortedJumps.of(controller, jumps)
    else:  # a fixed step flies across the jump times (diffrax clips adaptive steps only)
        controller = diffrax.ConstantStepSize()
        dt0 = dt

    n_phases = vehicle.n_phases
    n_events = len(events)
    terminal = jnp.array([e.terminal for e in events], dtype=bool)
    # One segment per phase and non-terminal event, and one more for a retry (`segment`).
    n_segments = n_phases + sum(not e.terminal for e in events) + 1
    conditions = solve.event_conditions(phased=n_phases > 1)
    n_conditions = int(n_phases > 1) + n_events
    # `segment`'s check of a missed crossing looks at the user events (the phase end, listed
    # first, is the one diffrax finds: it is never missed).
    can_miss = n_conditions >= 2 and n_events >= 1
    user = slice(n_conditions - n_events, None)
    # Reverse mode (the checkpointed adjoint) differentiates the event times itself.
    own_event_derivative = replay or isinstance(adjoint, diffrax.RecursiveCheckpointAdjoint)
    event = solve.diffrax_event(events, n_phases > 1, flat, conditions, own_event_derivative)
    solver_obj = SOLVERS[solver]()
    term = diffrax.ODETerm(traced_once(_FlatField(vector_field, flat)))

    def crossed(start, end):
        """Whether each event's condition, from `start` at the segment's start to `end` at its
        end, makes the change of sign diffrax fires on (`diffrax._integrate`: a fall from
        > 0 to <= 0, a rise from <= 0 to > 0, or any change of sign), so that a segment flown
        again from the same start fires it."""
        out = []
        for k, e in enumerate(events):
            a, b = start[k], end[k]
            if e.direction is False:
                out.append((a > 0) & (b <= 0))
            elif e.direction is True:
                out.append((a <= 0) & (b > 0))
            else:
                out.append(jnp.sign(a) != jnp.sign(b))
        return jnp.stack(out)

    def segment(carry, _):
        t_start, y, phase, t_phase, fired, done, ev_t, ev_y, ph_t, ph_y, status, mute = carry
        t_begin = jnp.where(done, t1, t_start)
        # constants: before the scan; mute: the conditions left out of a retry
        args = (vehicle, env, phase, t_phase, fired, constants, mute, events)
        # Each solve starts at a constant time. A start time that depends on the parameters
        # (an event's) enters through the state instead: y(t_s) = y + (t_s - t) f(t, y),
        # which changes no value (t_s = t) and carries the derivative exactly. Left in the
        # solve's t0, it reaches diffrax's clipping of steps to the jump times after it and
        # gives wrong derivatives (measured: 14 % off for the mass flow, through the tower-
        # clear and burnout events of the Falcon 9 ascent).
        # (y_start is the solve's start only: a segment not taken passes y on as it came, so
        # that a flight's end does not carry a later segment's start time t1; it did, and
        # d y_final / d t1 came out 0 instead of f.)
        y_start = _at_constant_start(t_begin, y, args)
        t_begin = jax.lax.stop_gradient(t_begin)
        diff = (flat.flatten(y_start), args, jnp.clip(ts, t_begin, t1), t1)
        static = (term, solver_obj, controller, event, t_begin, dt0, max_steps)
        if replay:
            outputs = _replay.solve(diff, static)
        else:
            outputs = solve.segment_outputs(solve.solve_segment(diff, static, adjoint=adjoint))
        seg_ys, t_end, y_end, event_mask, result, n_steps = outputs
        y_end = flat.unflatten(y_end)
        # Two conditions crossing in the solver's last step: diffrax finds the one listed
        # first (the phase end, then the events in order), even if the other crossed earlier;
        # the next segment would start past that one, which then never fires (a terminal
        # ground impact flown through). Such a segment is not taken: the next one flies it
        # again from the same start with only the conditions that crossed before its end.
        if can_miss:
            # (One call, of both ends: each call site is a copy of the conditions' code; the
            # conditions' one trace, shared with diffrax's calls.)
            both = jax.vmap(conditions, in_axes=(0, 0, None))(
                jnp.stack([t_begin, t_end]), _stack_rows(y_start, y_end), args
            )[:, user]
            hit = jnp.stack([jnp.asarray(m) for m in event_mask])
            # diffrax's own rule between the two ends: also a fall to exactly zero at the end
            # (a tie with the event found, within its root find), which the next segment,
            # starting there, would never fire. Never a condition that the retry could not
            # fire (a fall from exactly zero: the retry would fly on with the others muted).
            missed = ~mute[user] & ~hit[user] & crossed(both[0], both[1]) & jnp.any(hit)
            missed = jnp.concatenate([jnp.zeros(n_conditions - n_events, dtype=bool), missed])
            retry = jnp.any(missed) & ~done
        else:
            missed, retry = jnp.zeros_like(mute), jnp.asarray(False)
        if event and own_event_derivative:  # (diffrax's root find has none: `_at_event`)
            triggered = jnp.stack([jnp.asarray(m) for m in event_mask])
            t_end, y_end = _at_event(t_end, y_end, args, triggered, conditions)
        masks = [jnp.asarray(m) & ~done & ~retry for m in event_mask] if event else []
        phase_ended = masks[0] if n_phases > 1 else jnp.asarray(False)
        mask = jnp.stack(masks[n_phases > 1 :]) if n_events else jnp.zeros((0,), dtype=bool)
        ev_t = jnp.where(mask, t_end, ev_t)
        ev_y = _where_rows(mask, y_end, ev_y)
        next_phase, y_next = vehicle.transition(phase, t_end, y_end)
        next_phase = jnp.where(phase_ended, next_phase, phase)
        y_next = _select(phase_ended, y_next, y_end)
        # Every phase in (phase, next_phase] is entered now (a transition may skip a phase,
        # e.g. a burnout with no coast separates at once); skipped ones get the state before
        # the jump, the one landed in the state after it.
        index = jnp.arange(n_phases)
        entered = phase_ended & (index > phase) & (index <= next_phase)
        landed = entered & (index == next_phase)
        ph_t = jnp.where(entered, t_end, ph_t)
        ph_y = _where_rows(entered & ~landed, y_end, _where_rows(landed, y_next, ph_y))
        seg_status = solve.status(result, _all_finite(y_end))
        ok = diffrax.is_okay(result) & (seg_status != FlightStatus.nonfinite.value)
        new_done = done | ((jnp.any(mask & terminal) | (t_end >= t1) | ~ok) & ~retry)
        status = jnp.where(done | retry, status, seg_status)
        ys = flat.unflatten(seg_ys)
        taken = ~done & ~retry
        out = (ys, t_begin, t_end, taken, phase, n_steps * ~done)
        keep = done | retry  # (a retry starts again where this segment started)
        carry = (
            jnp.where(keep, t_start, t_end),
            _select(keep, y, y_next),
            next_phase,
            jnp.where(phase_ended, t_end, t_phase),
            fired | mask,
            new_done,
            ev_t,
            ev_y,
            ph_t,
            ph_y,
            status,
            jnp.where(retry, ~missed, False),
        )
        return carry, out

    # A non-finite initial state (possible only when traced, e.g. one sample of a batch) is
    # flagged `nonfinite` and replaced by a finite stand-in that is never integrated, so no
    # NaN reaches the solver, its adjoint, or a masked batch loss and its gradient.
    finite0 = _all_finite(y0)
    y0 = _select(finite0, y0, _stand_in(y0))
    view0 = DiagnosticsView(t0, y0, vehicle, env, 0)
    phase0 = vehicle.initial_phase(t0, y0, view0)
    # What the phase-end condition needs that is fixed for the flight, computed once here
    # instead of at every step and root-find iteration (`AbstractVehicle.flight_constants`).
    constants = vehicle.flight_constants(t0, y0, view0) if n_phases > 1 else None

    def rows(n):
        return jax.tree.map(lambda a: jnp.broadcast_to(a, (n,) + jnp.shape(a)), y0)

    carry0 = (
        t0,
        y0,
        jnp.asarray(phase0),
        t0,
        jnp.zeros((n_events,), dtype=bool),
        ~finite0,
        jnp.full((n_events,), jnp.inf),
        rows(n_events),
        jnp.where(jnp.arange(n_phases) == phase0, t0, jnp.inf),
        rows(n_phases),
        jnp.where(finite0, FlightStatus.ok.value, FlightStatus.nonfinite.value),
        jnp.zeros((n_conditions,), dtype=bool),
    )
    final, outs = jax.lax.scan(segment, carry0, None, length=n_segments)
    t_final, y_final, phase_final, _, fired, done, ev_t, ev_y, ph_t, ph_y, status, _ = final
    # Not done after the last segment (more retries than segments): the flight stopped short
    # of t1 without an end; reported as out of steps.
    status = jnp.where(done, status, FlightStatus.max_steps.value)
    seg_ys, seg_t0, seg_t1, seg_active, seg_phase, seg_steps = outs
    # A segment saved its output times in [start, end] only if it took a step: one that
    # ended where it began (no step accepted, e.g. max_steps at once) saved none.
    covers = (
        (seg_active & (seg_t1 > seg_t0))[:, None]
        & (seg_t0[:, None] <= ts)
        & (ts <= seg_t1[:, None])
    )
    valid = jnp.any(covers, axis=0)
    pick = jnp.argmax(covers, axis=0)
    cols = jnp.arange(ts.shape[0])
    ys = jax.tree.map(
        lambda seg, fin: jnp.where(
            valid.reshape((-1,) + (1,) * fin.ndim), seg[pick, cols], fin[None]
        ),
        seg_ys,
        y_final,
    )
    phases = jnp.where(valid, seg_phase[pick], phase_final)
    records = {
        e.name: _record(fired[k], ev_t[k], ev_y, k, t_final, y_final) for k, e in enumerate(events)
    }
    for p, name in enumerate(vehicle.phase_event_names(), start=1):
        records[name] = _record(jnp.isfinite(ph_t[p]), ph_t[p], ph_y, p, t_final, y_final)
    return Trajectory(
        ts=ts,
        ys=ys,
        phases=phases,
        valid=valid,
        t_final=t_final,
        y_final=y_final,
        events=records,
        status=status,
        num_steps=jnp.sum(seg_steps),
        vehicle=vehicle,
        env=env,
    )


class _Flat(eqx.Module):
    """The layout of a state PyTree as one vector, the form the solver integrates.

    diffrax applies each of its operations on the state (a stage's combination, the error
    estimate and its norm, interpolation at the output times) leaf by leaf: on XLA's CPU
    runtime as it runs by default each is a kernel launch per leaf, and a launch costs more
    than the arithmetic on a few numbers. With the state as one vector each is one launch.
    (Measured before launchjax compiled its loops whole, `launchjax.xla_flags`; not
    re-measured since.)
    """

    treedef: Any = eqx.field(static=True)
    shapes: tuple = eqx.field(static=True)

    @classmethod
    def of(cls, tree) -> _Flat:
        with_paths, treedef = jax.tree_util.tree_flatten_with_path(tree)
        for path, leaf in with_paths:
            kind = jnp.result_type(leaf)
            if not jnp.issubdtype(kind, jnp.floating):
                name = f"y0{jax.tree_util.keystr(path)}"
                raise ValueError(f"{name}: state leaves must be floating point, got {kind}")
        return cls(treedef, tuple(jnp.shape(leaf) for _, leaf in with_paths))

    def flatten(self, tree):
        leaves = jax.tree.leaves(tree)
        return jnp.concatenate([jnp.ravel(jnp.asarray(leaf, dtype=float)) for leaf in leaves])

    def unflatten(self, vector):
        """The PyTree of `vector` (shape (..., n): leading axes are kept on every leaf)."""
        lead = vector.shape[:-1]
        leaves, start = [], 0
        for shape in self.shapes:
            size = math.prod(shape)
            leaves.append(vector[..., start : start + size].reshape(lead + shape))
            start += size
        return jax.tree.unflatten(self.treedef, leaves)


class _FlatField(eqx.Module):
    """A vector field of state PyTrees as one of flat states (`_Flat`)."""

    field: Callable = eqx.field(static=True)
    flat: _Flat

    def __call__(self, t, y, args):
        return self.flat.flatten(self.field(t, self.flat.unflatten(y), args))


class _FlatNorm(eqx.Module):
    """`Tolerance.norm` of a flat state's error."""

    tolerance: Tolerance
    flat: _Flat

    def __call__(self, err):
        return self.tolerance.norm(self.flat.unflatten(err))


@functools.cache
def traced_once(f: Callable) -> Callable:
    """`f` under `eqx.filter_jit`: inside a traced program, a nested jit is traced to a jaxpr
    once per signature and shared by every call site, and JAX caches its JVP, linearisation,
    transpose and lowering per jaxpr. diffrax calls the vector field from several places of a
    solve (first step size, the step's stages, the adjoint's recomputation), and reverse mode
    transforms each of them; with the nested jit they reuse one transformed copy. Measured
    (2026-12-13, this 2-core VM): tracing and lowering the Falcon 9 flight 4.1 -> 2.4 s, the
    NESC 06 drop's reverse-mode gradient 17 -> 12 s; the same HLO after XLA's inlining, the
    same results to round-off."""
    return eqx.filter_jit(f)


def _at_constant_start(t_start, y, args):
    """The state y at t_start, to be integrated from the constant time stop_gradient(t_start).

    Its value is y; its derivative is that of y(t_s) = y + (t_s - t) f(t, y) at t = t_s, so a
    start time that depends on the parameters reaches the solve through the state. The vector
    field is evaluated only when the derivative is, not in the flight's own program (where it
    was 1.6k of the Falcon 9 flight's 18k lines of HLO).
    """
    dynamic, static = eqx.partition(args, eqx.is_array)

    @jax.custom_jvp
    def at(t_start, y, dynamic):
        zero = _exact_zero((t_start, y, dynamic))
        return jax.tree.map(lambda a: a + zero, y)

    @at.defjvp
    def at_jvp(primals, tangents):
        t_start, y, dynamic = primals
        dt, dy, _ = tangents
        f = _finite_field(t_start, y, eqx.combine(dynamic, static))
        moved = jax.tree.map(lambda d, fi: d - dt * fi, dy, f)
        return at(t_start, y, dynamic), moved

    return at(t_start, y, dynamic)


def _stack_rows(a, b):
    """Two states of one structure as one with a leading axis of 2."""
    return jax.tree.map(lambda x, z: jnp.stack([x, z]), a, b)


def _at_event(t, y, args, triggered, conditions):
    """The end (t, y) of a segment, with the derivative of the event time that ended it.

    For reverse mode: the conditions that diffrax's root find sees stop the gradient
    (`_solve.diffrax_event`), so its t has no derivative and y that of the state at a fixed
    time. Here the value is (t, y) and the derivative is the implicit function theorem's on
    the triggered conditions' sum g (the function that the root finder zeroes): g(t + dt,
    y + dy) = 0 to first order along the flight, so dt_event = dt - dg / (dg/dt), with
    dg/dt = g_t + g_y f(t, y), and the state moves by f (dt_event - dt) with it. No event
    triggered (t is t1): the input's derivative. As in `_at_constant_start`, nothing is
    evaluated in the flight's own program.
    """
    dynamic, static = eqx.partition(args, eqx.is_array)

    @jax.custom_jvp
    def at(t, y, dynamic, triggered):
        zero = _exact_zero((t, y, dynamic))
        return t + zero, jax.tree.map(lambda a: a + zero, y)

    @at.defjvp
    def at_jvp(primals, tangents):
        t, y, dynamic, triggered = primals
        dt, dy, ddynamic, _ = tangents
        # Differentiated w.r.t. the inexact leaves only (the others: the phase, flags).
        inexact, exact = eqx.partition(dynamic, eqx.is_inexact_array)
        d_inexact, _ = eqx.partition(ddynamic, eqx.is_inexact_array)

        def g(t, y, inexact):
            values = conditions(t, y, eqx.combine(inexact, exact, static))
            return jnp.sum(jnp.where(triggered, values, 0.0))

        f = _finite_field(t, y, eqx.combine(dynamic, static))
        _, dg = jax.jvp(g, (t, y, inexact), (dt, dy, d_inexact))
        _, rate = jax.jvp(lambda t, y: g(t, y, inexact), (t, y), (jnp.ones_like(t), f))
        hit = jnp.any(triggered) & (rate != 0) & jnp.isfinite(rate)
        shift = jnp.where(hit, -dg / jnp.where(hit, rate, 1.0), 0.0)
        moved = jax.tree.map(lambda d, fi: d + shift * fi, dy, f)
        return at(t, y, dynamic, triggered), (dt + shift, moved)

    return at(t, y, dynamic, triggered)


def _exact_zero(tree):
    """0.0 that depends on every inexact leaf of `tree`, for a custom_jvp's value.

    The value must depend on every input its derivative depends on: under vmap, JAX batches a
    custom_jvp's value as its primal function does and its tangent as the rule does, and a
    batched tangent of an unbatched value fails in the transpose (a shape error in the
    backward pass of a vmapped, dispersed batch). Adding this zero (NaN-safe: both branches
    are 0) makes them agree.
    """
    leaves = [x for x in jax.tree.leaves(tree) if eqx.is_inexact_array(x)]
    total = sum(jnp.sum(x) for x in leaves)
    return jnp.where(jnp.isnan(total), 0.0, 0.0)


def _finite_field(t, y, args):
    """The vector field at (t, y), non-finite components 0 (for a derivative's direction)."""
    f = vector_field(t, y, args)
    return jax.tree.map(lambda fi: jnp.where(jnp.isfinite(fi), fi, 0.0), f)


def _all_finite(tree):
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(leaf)) for leaf in jax.tree.leaves(tree)]))


def _stand_in(y: FlightState) -> FlightState:
    """A finite state of y's structure: on the equator at radius a, identity attitude."""
    return FlightState(
        r_i=jnp.array([WGS84_A, 0.0, 0.0]),
        v_i=jnp.zeros(3),
        q_ib=jnp.array([1.0, 0.0, 0.0, 0.0]),
        w_b=jnp.zeros(3),
        m=jnp.ones(()),
        extra=jax.tree.map(jnp.zeros_like, y.extra),
    )


def _select(pred, a, b):
    return jax.tree.map(lambda x, y: jnp.where(pred, x, y), a, b)


def _where_rows(mask, new, old):
    """Rows k of the stacked `old` replaced by `new` where mask[k]."""
    return jax.tree.map(lambda o, n: jnp.where(mask.reshape((-1,) + (1,) * n.ndim), n, o), old, new)


def _record(occurred, t, stacked, k, t_final, y_final):
    state = jax.tree.map(lambda a, f: jnp.where(occurred, a[k], f), stacked, y_final)
    return EventRecord(occurred=occurred, t=jnp.where(occurred, t, t_final), state=state)
