"""The parts of `launchjax.simulate` that are made of diffrax and optimistix classes.

`simulate` imports this module (and diffrax) on its first call, not when launchjax is
imported: diffrax, optimistix and lineax take ~0.35 s to import on the 2-core VM, a sixth of
a process's start, and a process that runs a stored flight program (`launchjax.programs`)
never needs them.
"""

from __future__ import annotations

from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from launchjax.dynamics import DiagnosticsView
from launchjax.trajectory import FlightStatus


class SortedJumps(diffrax.ClipStepSizeController):
    """diffrax's `ClipStepSizeController`, its jump times sorted once (when it is made).

    diffrax sorts them again at the start of every solve (in `wrap`, as sort(direction *
    jump_ts) for either direction of integration), so a sort ran inside `simulate`'s loop over
    the flight's segments, and XLA never compiles a loop that holds a sort as one function
    (`launchjax.xla_flags`): that loop's body ran kernel by kernel. Here the sorted times are
    reversed and negated for a backward direction instead, which is the same array. (A
    segment that starts at t1, after the flight ended, has the backward direction.) Measured,
    2-core VM, 2026-12-14, interleaved runs of `benchmarks.single_flight`: the Falcon 9 warm
    flight 9.8-10.2 -> 8.9-9.4 ms and its warm-cache start 3.4-3.5 -> 3.0-3.3 s, at a price
    in XLA compile time (7.2-7.5 -> 10.0-10.4 s: the loop is now one larger function); NESC
    case 06 0.96-1.07 against 1.29-1.69 ms.
    """

    @classmethod
    def of(cls, controller, jump_ts):
        """`controller` clipped to `jump_ts` (1-D), sorted by `sort_by_rank`, not `jnp.sort`.

        diffrax's constructor sorts with `jnp.sort`, and a flight is often inside a loop
        itself: a Monte Carlo chunk flies its samples one after another (`jax.lax.map`),
        each with its own jump times (a dispersed mass flow moves the burnout). That sort
        kept XLA from compiling the chunk's loop over samples as one function, so all of a
        sample's work outside the solver's loops (its dispersions, the solve's setup, the
        summary) ran kernel by kernel.
        """
        out = cls(controller)
        return eqx.tree_at(
            lambda s: s.jump_ts, out, sort_by_rank(jump_ts), is_leaf=lambda x: x is None
        )

    def wrap(self, direction):
        def flipped(ts):
            return None if ts is None else jnp.where(direction > 0, ts, -ts[::-1])

        return eqx.tree_at(
            lambda s: (s.step_ts, s.jump_ts, s.controller),
            self,
            (flipped(self.step_ts), flipped(self.jump_ts), self.controller.wrap(direction)),
            is_leaf=lambda x: x is None,
        )


class Resuming(diffrax.AbstractAdaptiveStepSizeController):
    """diffrax's `PIDController`, resuming its own step size after a step cut short.

    diffrax's `ClipStepSizeController` cuts a step to end on the next jump time, and the
    `PIDController` inside it sizes the following step from the step taken (t1 - t0 of the
    cut step, grown at most `factormax` = 10 x). After a cut to a small fraction of the step
    it asked for, the step size needs several steps to grow back. The worst case is a segment
    of `simulate` that starts just before a jump: the rocket's burnout event is found one ULP
    before the thrust curve's last knot (both at 3.9 s in the shared RocketPy case), so the
    coast's first step was cut to 4e-16 s and the next 14 steps grew it 10 x each, to 0.1 s.

    Here, when an accepted step was shorter than the step this controller proposed for it and
    the PID controller's growth for the next is capped at `factormax` (so the cut, not the
    error, sized it), the next step is that proposal. Its error is still checked: a step
    after a jump that the new vector field needs shorter is rejected and shortened as usual.
    Every other step is the `PIDController`'s. Measured (2-core VM, 2026-12-25): the shared
    RocketPy case's 32 dispersed rockets 162.7 -> 147.5 steps a flight, their apogees from a
    1e-5 x tighter Dopri8 flight median 2.9 -> 2.7 mm, at most 8.6 -> 12.4 mm; a chunk of 256
    in 0.91 x the time (paired rounds in one process); the Falcon 9 campaign's steps
    unchanged (samples 0-63: 376.98 -> 376.95 a flight).
    """

    controller: diffrax.PIDController

    @property
    def rtol(self):
        return self.controller.rtol

    @property
    def atol(self):
        return self.controller.atol

    @property
    def norm(self):
        return self.controller.norm

    def wrap(self, direction):
        return Resuming(self.controller.wrap(direction))

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        t_next, inner = self.controller.init(terms, t0, t1, y0, dt0, args, func, error_order)
        return t_next, (inner, jax.lax.stop_gradient(t_next - t0))

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, state):
        inner, proposed = state
        keep, next_t0, next_t1, made_jump, inner, result = self.controller.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, inner
        )
        dt = next_t1 - next_t0
        capped = dt >= 0.999 * self.controller.factormax * (t1 - t0)
        resume = keep & (t1 - t0 < proposed) & capped
        next_t1 = jnp.where(resume, next_t0 + jnp.maximum(dt, proposed), next_t1)
        proposed = jax.lax.stop_gradient(next_t1 - next_t0)
        return keep, next_t0, next_t1, made_jump, (inner, proposed), result


def sort_by_rank(x):
    """`jnp.sort` of a short 1-D array without XLA's sort: each element goes to its rank
    (the number of elements before it in sorted order, ties by position), by comparisons,
    selects and sums, O(n^2) for the few jump times of a flight. The same values as
    `jnp.sort` (NaN last, as there), except that -0.0 comes out as 0.0 and a subnormal as 0.0
    (the sum flushes it; a jump time never is one); a loop that holds it is still compiled as
    one function (`SortedJumps.of`)."""
    x = jnp.asarray(x)
    n = x.shape[0]
    # NaN sorts last in jnp.sort; comparisons with NaN are False, so compare by (isnan, x).
    nan = jnp.isnan(x)
    key = jnp.where(nan, 0.0, x)
    index = jnp.arange(n)
    a_nan, b_nan = nan[:, None], nan[None, :]
    a, b = key[:, None], key[None, :]
    before = jnp.where(
        a_nan == b_nan,
        (b < a) | ((b == a) & (index[None, :] < index[:, None])),
        a_nan,  # b (a number) comes before a (NaN)
    )
    rank = jnp.sum(before, axis=1)
    return jnp.sum(jnp.where(rank[None, :] == index[:, None], x[None, :], 0.0), axis=1)


class BracketState(eqx.Module):
    lo: jax.Array  # the bracket [lo, hi] of the root: g(lo) g(hi) <= 0 once both are known
    g_lo: jax.Array
    hi: jax.Array
    g_hi: jax.Array
    side: jax.Array  # the end the last point replaced: -1 lo, +1 hi, 0 none yet
    g_last: jax.Array  # g at the last point
    step: jax.Array


class EventRootFinder(optx.AbstractRootFinder):
    """The Illinois method (regula falsi that halves a stuck end's value) on diffrax's event
    function, within the step that holds the event.

    diffrax hands the root finder one value per event: the triggered event's condition, and
    exactly 0 for every other (or, when none triggered, the same distance to the step's end for
    all); their sum g is the triggered condition. The first two evaluations are g at the
    step's ends (`options` lower and upper: a sign change, by construction), each later one at
    the Illinois point of the bracket. One evaluation of g per iteration and no derivative, so
    the compiled root find holds one copy of the event conditions, where Newton's method holds
    them and their linearisation (and `optx.Newton` a lineax least-squares solve besides).
    Superlinear (order ~1.44); the bracket shrinks from both ends. It stops when g = 0 or the
    bracket is narrower than atol + rtol |t| [s] (the root is then within that of the last
    point, which it returns), or at once with the step's end when the ends show no sign change
    (round-off at a condition that is ~0 there). The event time's derivative is the implicit
    function theorem's, which does not depend on the method: `simulate`'s in reverse mode
    (the conditions stop the gradient there, `diffrax_event`), `optx.root_find`'s in forward.
    """

    rtol: float
    atol: float
    norm: Callable = optx.max_norm  # required of a root finder; unused (y is a scalar)

    def init(self, fn, y, args, options, f_struct, aux_struct, tags):
        del fn, args, f_struct, aux_struct, tags
        lo = jnp.asarray(options["lower"], dtype=jnp.result_type(y))
        hi = jnp.asarray(options["upper"], dtype=lo.dtype)
        inf = jnp.full_like(lo, jnp.inf)
        return BracketState(lo, inf, hi, inf, jnp.array(0), inf, jnp.array(0))

    def step(self, fn, y, args, options, state, tags):
        del y, options, tags
        s = state
        slope = s.g_hi - s.g_lo
        point = jnp.where(
            slope == 0,
            0.5 * (s.lo + s.hi),
            s.hi - s.g_hi * (s.hi - s.lo) / jnp.where(slope == 0, 1.0, slope),
        )
        first, second, later = s.step == 0, s.step == 1, s.step >= 2
        t = jnp.where(first, s.lo, jnp.where(second, s.hi, point))
        out, aux = fn(t, args)
        g = sum(jax.tree.leaves(out))
        # A later point replaces the end whose value has its sign; when the same end is
        # replaced twice in a row the other end's value is halved (Illinois: no stagnation).
        at_hi = later & (jnp.sign(g) == jnp.sign(s.g_hi))
        at_lo = later & ~at_hi
        g_lo = jnp.where(at_hi & (s.side == 1), 0.5 * s.g_lo, s.g_lo)
        g_hi = jnp.where(at_lo & (s.side == -1), 0.5 * s.g_hi, s.g_hi)
        new = BracketState(
            lo=jnp.where(at_lo, t, s.lo),
            g_lo=jnp.where(first | at_lo, g, g_lo),
            hi=jnp.where(at_hi, t, s.hi),
            g_hi=jnp.where(second | at_hi, g, g_hi),
            side=jnp.where(at_hi, 1, jnp.where(at_lo, -1, s.side)),
            g_last=g,
            step=s.step + 1,
        )
        # Until both ends are known the estimate is the step's end (diffrax's y0).
        return jnp.where(later, t, s.hi), new, aux

    def terminate(self, fn, y, args, options, state, tags):
        del fn, args, options, tags
        s = state
        no_change = (s.step == 2) & (jnp.sign(s.g_lo) * jnp.sign(s.g_hi) > 0)
        narrow = jnp.abs(s.hi - s.lo) < self.atol + self.rtol * jnp.abs(y)
        done = (s.step >= 3) & (narrow | (s.g_last == 0))
        return done | no_change, optx.RESULTS.successful

    def postprocess(self, fn, y, aux, args, options, state, tags, result):
        del fn, args, options, state, tags, result
        return y, aux, {}


def event_conditions(phased: bool):
    """The conditions of a solve, stacked: [phase end (if phased)] + the user events (the
    last item of `args`), fired ones masked (1). A function (t, state, args) of the
    unflattened `FlightState`, traced once and shared by every caller: diffrax's conditions
    (`diffrax_event`) and the event times' derivative (`simulate._at_event`)."""

    def values(t, y, args):
        # The events come in `args`, not from the closure: their parameters (an impact
        # altitude, a target orbit) are then stopped with the rest for diffrax's root find and
        # differentiated by `simulate._at_event` (closed over, reverse mode saw a zero
        # Jacobian for the event time and failed).
        vehicle, env, phase, t_phase, fired, constants, mute, events = args
        diag = DiagnosticsView(t, y, vehicle, env, phase)
        out = [vehicle.phase_end(phase, t, y, diag, t_phase, constants)] if phased else []
        # Fired events, and those that cannot happen on the pad while the vehicle is held
        # there (`AbstractEvent.on_pad`), are a constant: no crossing within the segment.
        held = vehicle.held(phase)
        out += [
            jnp.where(fired[k] | (held & (not ev.on_pad)), 1.0, ev.condition(t, y, diag))
            for k, ev in enumerate(events)
        ]
        # mute: the conditions left out of a segment flown again (`simulate`): constant.
        return jnp.where(mute, 1.0, jnp.stack([jnp.asarray(v, dtype=float) for v in out]))

    # Every condition comes from one nested jit, traced once (at its first call) and shared:
    # diffrax calls each condition at the solve's start, at every step's end and in the root
    # find, and, traced one by one, each call traced its own view of the diagnostics (the
    # phase end alone the whole environment). XLA merges the calls again (they have the same
    # operands; the optimised Falcon 9 program has 651 kernels either way). Measured (2-core
    # VM, 2026-12-18, three alternating pairs of fresh processes): tracing the Falcon 9 flight
    # 2.5-3.4 -> 1.9-2.4 s, the same flight to the bit; NESC case 06 (one condition) unchanged.
    return eqx.filter_jit(values)


def diffrax_event(events, phased: bool, flat, conditions, stopped: bool):
    """One diffrax Event on `conditions`, `event_conditions(events, phased)`; the solver's
    state is the flat vector of `flat`.

    With `stopped` the conditions see their inputs through `stop_gradient`: the event time
    that diffrax's root find returns has no derivative in reverse mode, and `simulate` gives
    the end of a segment the event time's derivative itself (`simulate._at_event`). diffrax
    differentiates its root find by the implicit function theorem through lineax, as a
    least-squares problem on one value per event (an n x 1 Jacobian: a LAPACK QR), and XLA
    never compiles a loop that holds a library call as one function (`launchjax.xla_flags`):
    the reverse-mode gradient's loop over the flight's segments ran kernel by kernel, and the
    QR took compile time besides. Only for reverse mode: in forward mode diffrax still solves
    the (now zero) implicit-function system, and the zero Jacobian gives NaN.

    A stopped condition still has the derivative 1 w.r.t. its time (``t - stop_gradient(t)``
    is exactly 0 in value), so the implicit-function system diffrax's reverse mode solves is
    never singular: its root's derivative is 0 w.r.t. everything else, as intended. With the
    conditions wholly stopped it was 0 / 0: lineax raised "A linear solver returned non-finite"
    under ``EQX_ON_ERROR=raise`` (equinox imported before launchjax), and under ``vmap``, where
    the root find runs for every lane once one has an event, the lanes whose segment ended
    without one came back NaN.
    """

    def make(k):
        def cond(t, y, args, **kwargs):
            if stopped:
                t = jnp.asarray(t)
                value = conditions(*_stopped((t, flat.unflatten(y), args)))[k]
                return value + (t - jax.lax.stop_gradient(t))
            return conditions(t, flat.unflatten(y), args)[k]

        return cond

    conds = [make(k) for k in range(int(phased) + len(events))]
    if not conds:
        return None
    return diffrax.Event(
        cond_fn=conds,
        # The bracket is closed to atol + rtol t = 1e-8 s (+ 1e-12 t); the returned time, the
        # last Illinois point, is far closer to the root (the closed-form tests measure
        # 1e-15 - 3e-10 s). Unlike optx.Newton, which also needed |c| < atol in the
        # condition's own units and, at atol 1e-12, never converged on the ellipsoid's
        # round-off (geodetic height ~1e-9 m), the bracket test has no such floor.
        root_finder=EventRootFinder(rtol=1e-12, atol=1e-8),
        direction=([False] if phased else []) + [e.direction for e in events],
    )


def solve_segment(diff, static, *, dense: bool = False, adjoint=None):
    """diffrax's solve of one of `simulate`'s segments, saving the output times and the end.

    `diff` = (y0, args, ts, t1), the inputs that can carry a derivative; `static` = (term,
    solver, controller, event, t0, dt0, max_steps). `dense` also keeps the dense output
    (`launchjax._replay`'s forward pass); `adjoint` is diffrax's (None: its default)."""
    y0, args, ts, t1 = diff
    term, solver, controller, event, t0, dt0, max_steps = static
    return diffrax.diffeqsolve(
        term,
        solver,
        t0,
        t1,
        dt0,
        y0,
        args=args,
        saveat=diffrax.SaveAt(
            subs=[diffrax.SubSaveAt(ts=ts), diffrax.SubSaveAt(t1=True)], dense=dense
        ),
        stepsize_controller=controller,
        event=event,
        max_steps=max_steps,
        throw=False,
        **({} if adjoint is None else {"adjoint": adjoint}),
    )


def segment_outputs(sol):
    """(ys at the output times, t_end, y_end, event mask, result, steps) of `solve_segment`."""
    mask = tuple(jnp.asarray(m) for m in sol.event_mask) if sol.event_mask is not None else ()
    return sol.ys[0], sol.ts[1][0], sol.ys[1][0], mask, sol.result, sol.stats["num_steps"]


def _stopped(tree):
    """`tree` with a stopped gradient on each array leaf (other leaves as they are)."""
    return jax.tree.map(lambda a: jax.lax.stop_gradient(a) if eqx.is_array(a) else a, tree)


def status(result, finite):
    """The `FlightStatus` code of a segment: diffrax's `result`, or nonfinite unless `finite`
    (the segment's end state is)."""
    code = jnp.where(
        result == diffrax.RESULTS.successful,
        FlightStatus.ok.value,
        jnp.where(
            result == diffrax.RESULTS.event_occurred,
            FlightStatus.event.value,
            jnp.where(
                result == diffrax.RESULTS.max_steps_reached,
                FlightStatus.max_steps.value,
                FlightStatus.solver_failed.value,
            ),
        ),
    )
    return jnp.where(finite, code, FlightStatus.nonfinite.value)
