"""`ReplayAdjoint`: reverse mode through a segment's accepted steps (`launchjax.simulate`).

The forward pass is diffrax's solve with its dense output kept: each accepted step's start
state and stage increments (`SaveAt(dense=True)`). The backward pass walks those steps back,
last to first, and transposes each one stage at a time, at the stage's state rebuilt from the
saved increments (`_step_vjp`), with the interpolations of the output times and of the end
that fall in it. What it leaves out is everything of the solve that has no derivative: the
rejected steps, the error estimate and step-size control (diffrax stops their gradient), the
event checks and root find (`simulate` gives the event times their derivative itself:
`simulate._at_event`), the saving. diffrax's checkpointed adjoint recomputes and transposes
all of those at every step. The gradient is the same, to round-off: the steps' times have no
derivative either way (`tests/test_replay_adjoint.py`), except w.r.t. t1: where a segment ends
at t1, diffrax differentiates its last step's length, cut to end there, and the replay gives
the flow's own derivative, f(t1, y(t1)); they differ by that step's error (~1e-7 relative at
the default tolerances). Measured: the 10-parameter Falcon 9
crosswind gradient 3.4-4.0 x its flight against 4.7-4.9 x (`docs/performance_history.md`,
twentieth session).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from launchjax._solve import segment_outputs, solve_segment


@eqx.filter_custom_vjp
def solve(diff, static):
    """One segment's diffeqsolve: (ys at ts, t_end, y_end, event mask, result, steps).

    `diff` = (y0, args, ts, t1), the inputs with a derivative (ts and t1 through the
    interpolation and the end); `static` = (term, solver, controller, event, t0, dt0,
    max_steps), t0 a constant (`simulate` gives a segment's start time its derivative through
    the state)."""
    return segment_outputs(solve_segment(diff, static))


@solve.def_fwd
def _solve_fwd(perturbed, diff, static):
    del perturbed
    sol = solve_segment(diff, static, dense=True)
    out = segment_outputs(sol)
    dense = sol.interpolation
    return out, (dense.ts, dense.infos, dense.ts_size - 1, out[1], out[2])


@solve.def_bwd
def _solve_bwd(residuals, grad_obj, perturbed, diff, static):
    step_ts, infos, n_acc, t_end, y_end = residuals
    ys_bar, t_end_bar, y_end_bar = grad_obj[:3]
    y0, args, ts, t1 = diff
    term, solver, controller, _, _, _, _ = static
    y0_p, args_p, ts_p, t1_p = perturbed

    ys_bar = jnp.zeros((ts.shape[0], y0.shape[0])) if ys_bar is None else ys_bar
    y_end_bar = jnp.zeros_like(y0) if y_end_bar is None else y_end_bar
    ys_bar = jnp.where(jnp.isfinite(ys_bar), ys_bar, 0.0)
    # diffrax saves each accepted step's dense output with the next step's start, which is
    # past the step's end when the step was clipped to a jump time (`_before_jumps`).
    starts = step_ts
    ends = _before_jumps(step_ts, getattr(controller, "jump_ts", None))
    dyn_p, dyn_rest = eqx.partition(args, args_p)
    step_vjp = _step_vjp(solver, term, dyn_rest)

    def interp(info, t_a, t_b, t):
        return solver.interpolation_cls(t0=t_a, t1=t_b, **info).evaluate(t)

    live = ts <= t_end
    p0 = jnp.sum(live) - 1
    zero_dyn = jax.tree.map(jnp.zeros_like, dyn_p)

    def body(carry):
        k, y_bar, dyn_bar, p, ts_bar = carry
        t_a, t_b = starts[k], ends[k + 1]
        info = jax.tree.map(lambda a: a[k], infos)
        last = k == n_acc - 1
        # The dense output's cotangent: the end's (the last step) and the output times'.
        _, end_lin = jax.vjp(lambda d: interp(d, t_a, t_b, t_end), info)
        (info_bar,) = end_lin(jnp.where(last, y_end_bar, 0.0))

        def out_cond(c):
            # diffrax saves an output time in the first step that ends at or after it: past
            # the previous step's end, which is one ulp before a jump where the step starts
            # one ulp after it (an output at the jump is the later step's, its one-sided
            # derivative the later side's).
            p = c[0]
            return (p >= 0) & ((ts[jnp.maximum(p, 0)] > ends[k]) | (k == 0))

        def out_body(c):
            p, info_bar, ts_bar = c
            if ts_p:
                _, out_lin = jax.vjp(lambda d, t: interp(d, t_a, t_b, t), info, ts[p])
                d_bar, t_bar = out_lin(ys_bar[p])
                ts_bar = ts_bar.at[p].set(t_bar)
            else:
                _, out_lin = jax.vjp(lambda d: interp(d, t_a, t_b, ts[p]), info)
                (d_bar,) = out_lin(ys_bar[p])
            return p - 1, jax.tree.map(jnp.add, info_bar, d_bar), ts_bar

        p, info_bar, ts_bar = jax.lax.while_loop(out_cond, out_body, (p, info_bar, ts_bar))
        y_bar_a, d_bar = step_vjp(t_a, t_b, info, dyn_p, jnp.where(last, 0.0, y_bar), info_bar)
        return k - 1, y_bar_a, jax.tree.map(jnp.add, dyn_bar, d_bar), p, ts_bar

    carry = (n_acc - 1, jnp.zeros_like(y0), zero_dyn, p0, jnp.zeros_like(ts))
    _, y_bar, dyn_bar, _, ts_bar = jax.lax.while_loop(lambda c: c[0] >= 0, body, carry)
    # No step taken (t0 == t1): the outputs and the end are y0.
    none = n_acc == 0
    at_start = y_end_bar + jnp.sum(jnp.where(live[:, None], ys_bar, 0.0), axis=0)
    y_bar = y_bar + jnp.where(none, at_start, 0.0)
    t1_bar = None
    if t1_p:
        f_end = term.vf(t_end, y_end, args)
        reached = (t_end == t1) & ~none
        t_end_bar = 0.0 if t_end_bar is None else t_end_bar
        t1_bar = jnp.where(reached, jnp.vdot(y_end_bar, f_end) + t_end_bar, 0.0)
    return (y_bar if y0_p else None, dyn_bar, ts_bar if ts_p else None, t1_bar)


def _step_vjp(solver, term, dyn_rest):
    """(t_a, t_b, dense info, dyn_p, y1 cotangent, dense info cotangent) -> (y0 cotangent,
    dyn_p cotangent) of one step of `solver` from its saved dense info.

    For an explicit Runge-Kutta method (a Butcher tableau: Tsit5, Dopri5, Dopri8, Bosh3,
    Heun), the info holds the stage increments k_i = h f(t_i, Y_i), Y_i = y0 + sum_j a_ij
    k_j, and y1 = y0 + sum_i b_i k_i: the stages are transposed one by one, last to first,
    each at its stage state rebuilt from the saved increments (one linearisation of the
    vector field per stage, and one copy of it in the program, in a loop over the stages).
    A stage whose increment has no cotangent (the FSAL stage, which only the interpolation
    uses, in a step that holds no output time) is skipped. Other solvers (Euler): the
    step is taken again from its start and transposed."""
    tableau = getattr(solver, "tableau", None)
    if not isinstance(tableau, diffrax.ButcherTableau) or tableau.a_diagonal is not None:

        def generic(t_a, t_b, info, dyn_p, y1_bar, info_bar):
            def step(y, d):
                a = eqx.combine(d, dyn_rest)
                state = solver.init(term, t_a, t_b, y, a)
                y1, _, dense, _, _ = solver.step(term, t_a, t_b, y, a, state, made_jump=False)
                return y1, dense

            _, lin = jax.vjp(step, info["y0"], dyn_p)
            return lin((y1_bar, info_bar))

        return generic
    n_stages = len(tableau.b_sol)
    a_np = np.zeros((n_stages, n_stages))
    for i, row in enumerate(tableau.a_lower, start=1):
        a_np[i, : len(row)] = row
    a = jnp.asarray(a_np)
    c = jnp.asarray(np.concatenate([[0.0], np.asarray(tableau.c)]))
    b = jnp.asarray(tableau.b_sol)

    def erk(t_a, t_b, info, dyn_p, y1_bar, info_bar):
        y0, ks = info["y0"], info["k"]
        h = t_b - t_a
        y1_total = y1_bar + info_bar["y1"]
        k_bar = b[:, None] * y1_total[None, :] + info_bar["k"]
        y0_bar = y1_total + info_bar["y0"]

        def stage(i, carry):
            k_bar, y0_bar, d_bar = carry
            l = n_stages - 1 - i
            t_l = jnp.where(c[l] == 1, t_b, t_a + c[l] * h)  # (diffrax's stage times)
            y_l = y0 + a[l] @ ks

            def transpose(k_bar, y0_bar, d_bar):
                def increment(y, d):
                    return h * term.vf(t_l, y, eqx.combine(d, dyn_rest))

                _, lin = jax.vjp(increment, y_l, dyn_p)
                y_l_bar, d_l_bar = lin(k_bar[l])
                k_bar = k_bar + a[l][:, None] * y_l_bar[None, :]
                return k_bar, y0_bar + y_l_bar, jax.tree.map(jnp.add, d_bar, d_l_bar)

            return jax.lax.cond(
                jnp.any(k_bar[l] != 0),
                transpose,
                lambda *x: x,
                k_bar,
                y0_bar,
                d_bar,
            )

        zero = jax.tree.map(jnp.zeros_like, dyn_p)
        _, y0_bar, d_bar = jax.lax.fori_loop(0, n_stages, stage, (k_bar, y0_bar, zero))
        return y0_bar, d_bar

    return erk


def _before_jumps(starts, jump_ts):
    """The end of the step before each step start. diffrax's `ClipStepSizeController` ends a
    step at prevbefore(jump) and starts the next at nextafter(jump), skipping the jump time
    itself (a discontinuity from either side): a start one ulp past a jump time is two ulps
    past the end before it. The value at the ends does not depend on this, but derivatives
    do: a parameter that moves a jump (a pitch kick's start) changes the vector field's
    derivative across it, and a stage at the wrong side of it weighs that in."""
    if jump_ts is None:
        return starts
    down = jnp.nextafter(starts, -jnp.inf)
    after = jnp.any(down[:, None] == jump_ts[None, :], axis=1)
    return jnp.where(after, jnp.nextafter(down, -jnp.inf), starts)
