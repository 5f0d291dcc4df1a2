"""Gradient-based tuning through the flight: gradients vs finite differences, forward vs
reverse mode, recovery of a known parameter, and the non-finite guard.

The problem is small on purpose (a ballistic body, one compiled gradient program per mode):
the drag coefficient and the launch speed that give a known impact range and peak dynamic
pressure are recovered from a detuned start. The drag coefficient moves the impact event,
so the gradients include the event time's dependence (implicit function theorem).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_montecarlo import _model

from launchjax.dispersions import DispersionSet
from launchjax.montecarlo import MonteCarlo
from launchjax.tuning import (
    Limit,
    Minimize,
    Parameter,
    PathIntegral,
    PathMax,
    Target,
    Tuner,
    TuningError,
)

TRUE_CD = 0.3


def _campaign(cd):
    model = eqx.tree_at(lambda m: m.vehicle.aero.cd, _model(), np.asarray(cd))
    return MonteCarlo(
        model,
        DispersionSet([]),
        t1=60.0,
        ts=np.linspace(0, 60, 61),
        max_steps=512,
        history_channels=["qbar_pa"],
    )


@pytest.fixture(scope="module")
def truth():
    mc = _campaign(TRUE_CD)
    summary, hist = eqx.filter_jit(mc.fly)(mc.model)
    return float(summary["impact_downrange_m"]), float(np.nanmax(np.asarray(hist["qbar_pa"])))


def _dispersed(dispersions, **kw):
    """The true campaign's model with `dispersions` (a `DispersionSet`)."""
    return MonteCarlo(
        _campaign(TRUE_CD).model,
        dispersions,
        t1=60.0,
        ts=np.linspace(0, 60, 61),
        max_steps=512,
        **kw,
    )


def _terms(truth):
    downrange, _ = truth
    return [
        Target("impact_downrange_m", downrange, scale=100.0),
        # Inactive at the solution (the start's peak q is far below 1 MPa): must not bias it.
        Limit("max_qbar_pa", 1e6, scale=1e3),
        PathMax("qbar_pa", scale=1e5, weight=1e-6),
    ]


@pytest.fixture(scope="module")
def tuner(truth):
    mc = _campaign(0.45)
    return Tuner(mc, [Parameter("vehicle.aero.cd", "positive")], _terms(truth))


def test_gradient_matches_central_differences_over_a_step_sweep(tuner):
    value, grad = tuner.value_and_grad()
    g = float(grad[0])
    errors = []

    def loss(u):  # the value of the compiled gradient program (no second compilation)
        return float(tuner.value_and_grad(u)[0])

    for h in (1e-2, 1e-3, 1e-4, 1e-5):
        fd = (loss([h]) - loss([-h])) / (2 * h)
        errors.append(abs(fd - g) / abs(g))
    # V-shaped sweep: truncation at large steps, round-off at small ones; the best is tight.
    assert min(errors) < 1e-5, errors
    assert float(value) == pytest.approx(loss([0.0]), rel=1e-15)


def _every_term(truth):
    """One active term of each kind (the first three are the tuner's)."""
    return _terms(truth) + [
        Limit("impact_downrange_m", 1.1 * truth[0], scale=100.0, side="lower"),  # active
        Minimize("impact_time_s", scale=10.0),  # flight time to impact [s]
        PathIntegral("qbar_pa", scale=1e4),
    ]


@pytest.fixture(scope="module")
def per_term(tuner, truth):
    """u -> (term values, d term / d u): forward mode through the flight, one program."""
    terms = _every_term(truth)
    mc = tuner.mc

    def values(u):
        summary, hist = mc.fly(tuner.model_at(u), adjoint=diffrax.ForwardMode())
        return jnp.stack([t(summary, hist) for t in terms])

    fn = eqx.filter_jit(lambda u: (values(u), jax.jacfwd(values)(u)))
    return lambda u: tuple(np.asarray(a) for a in fn(jnp.asarray(u, dtype=float)))


def test_forward_and_reverse_mode_agree(tuner, per_term):
    """The tuner's reverse-mode gradient (`ReplayAdjoint`) and forward mode (jacfwd
    through diffrax.ForwardMode) of the same loss, away from the start."""
    v_f, j_f = per_term([0.1])
    v_r, g_r = tuner.value_and_grad([0.1])
    n = len(tuner.terms)
    assert float(np.sum(v_f[:n])) == pytest.approx(float(v_r), rel=1e-12)
    np.testing.assert_allclose(np.sum(j_f[:n], axis=0), np.asarray(g_r), rtol=1e-9)


def test_the_replayed_and_checkpointed_reverse_modes_agree(tuner):
    """`adjoint="checkpointed"` (diffrax's adjoint, a checkpoint per step) and the default
    (`ReplayAdjoint`) differentiate the same steps: the same gradient to round-off."""
    checkpointed = Tuner(tuner.mc, tuner.params, tuner.terms, adjoint="checkpointed")
    v_c, g_c = checkpointed.value_and_grad([0.1])
    v_r, g_r = tuner.value_and_grad([0.1])
    assert float(v_c) == float(v_r)
    np.testing.assert_allclose(np.asarray(g_c), np.asarray(g_r), rtol=1e-12)


def test_every_term_gradient_matches_central_differences(per_term, truth):
    """Each kind of term (target, limit both sides, minimize, path max, path integral) on
    its own, w.r.t. a drag coefficient that moves the impact event, over a step sweep."""
    values, jac = per_term([0.0])
    names = [type(t).__name__ for t in _every_term(truth)]
    fds = np.array(
        [(per_term([h])[0] - per_term([-h])[0]) / (2 * h) for h in (1e-2, 1e-3, 1e-4, 1e-5)]
    )
    for k, name in enumerate(names):
        if k == 1:  # the tuner's limit, far inside: exactly flat
            assert jac[k, 0] == 0.0 and np.all(fds[:, k] == 0.0), (name, values[k])
            continue
        errors = np.abs(fds[:, k] - jac[k, 0]) / abs(jac[k, 0])
        assert errors.min() < 1e-5, (name, values[k], jac[k, 0], errors)


def test_tuning_recovers_the_drag_coefficient(tuner):
    out = tuner.run(steps=60, progress=False)
    assert out["values"]["vehicle.aero.cd"] == pytest.approx(TRUE_CD, rel=1e-3)
    assert out["loss"] < 1e-4 * out["initial_loss"]
    hist = out["history"]
    assert len(hist) == 60 and {"loss", "grad_norm", "values", "seconds"} <= set(hist[0])
    assert float(out["model"].vehicle.aero.cd) == pytest.approx(out["values"]["vehicle.aero.cd"])


def test_bounded_parameter_stays_in_its_bounds(tuner):
    p = Parameter("vehicle.aero.cd", "bounded", lo=0.4, hi=0.5)
    assert p.value(50.0, 0.45) <= 0.5 and p.value(-50.0, 0.45) >= 0.4
    assert float(p.value(0.0, 0.45)) == pytest.approx(0.45, rel=1e-12)


def test_non_finite_loss_stops_naming_the_step(tuner):
    """A step that drives the drag coefficient to infinity (the gradient scaled by 1e300,
    uphill) makes the flight, hence the loss, non-finite: the loop stops at step 1."""
    import optax

    with pytest.raises(TuningError, match=r"step 1: the (loss|gradient)"):
        tuner.run(steps=3, optimizer=optax.scale(1e300), progress=False)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(params=[Parameter("vehicle.aero.cdd")]), "has no field 'cdd'"),
        (dict(params=[Parameter("vehicle.aero.cd", "bounded", lo=0.5, hi=0.6)]), "lo < start"),
        (dict(params=[Parameter("vehicle.aero.cd", "linear", scale=0.0)]), "scale = 0.0"),
        (dict(terms=[PathMax("mach", 1.0)]), "history_channels"),
        (dict(samples=1), "samples must be"),
        (dict(aggregate="max"), "aggregate"),
    ],
)
def test_bad_tuning_setups_are_rejected(tuner, kwargs, match):
    args = dict(params=tuner.params, terms=tuner.terms) | kwargs
    params, terms = args.pop("params"), args.pop("terms")
    with pytest.raises(ValueError, match=match):
        Tuner(tuner.mc, params, terms, **args)


def test_a_misspelt_outcome_names_the_term_before_any_flight(tuner):
    # Found as the loss is traced (before: a bare KeyError from inside the trace).
    bad = Tuner(tuner.mc, tuner.params, [Target("final_altitud_m", 0.0, scale=1.0)])
    with pytest.raises(ValueError, match=r"Target\('final_altitud_m'\): no such outcome.*final_"):
        bad.loss()


# --- robust tuning ------------------------------------------------------------------------
#
# The vehicle's mass is dispersed (20 %, 1 sigma). Drag is what makes the impact range depend
# on the mass (deceleration q S cd / m), so the spread of the range grows with cd. Hitting a
# range with cd and the eastward launch speed has a one-parameter family of solutions. The
# target here is the start's own range (the `truth` flight), so the start is already the
# nominal optimum (nominal loss 0, gradient 0: nominal tuning stays there). The robust loss,
# the mean squared miss over dispersed flights (= bias^2 + variance), slides along the family
# to less drag and a faster launch, and so shrinks the Monte Carlo spread of the range.


def test_robust_tuning_shrinks_the_monte_carlo_spread_of_the_target(truth):
    import optax

    from launchjax.dispersions import Dispersion, Normal

    target = truth[0]
    mc = _dispersed(
        DispersionSet([Dispersion("mass", "y0.m", Normal(0.2), mode="relative")]), seed=11
    )
    params = [
        Parameter("vehicle.aero.cd", "positive"),
        Parameter("y0.v_i[1]", "linear", scale=20.0),  # mostly eastward at this site [m/s]
    ]
    tuner = Tuner(mc, params, [Target("impact_downrange_m", target, scale=100.0)], samples=8)
    # L-BFGS without a line search, where Adam(0.1) took 150 steps: measured loss 7.4 -> 0.0027
    # in 40 steps, c_d 0.0045, spread of the range 200 m -> 3.9 m (25 steps: still biased).
    robust = tuner.run(steps=40, optimizer=optax.lbfgs(0.5, linesearch=None), progress=False)
    check = np.arange(100, 164)  # 64 other samples than the 8 tuned on
    miss = {
        "nominal": mc.run_indices(check)["impact_downrange_m"] - target,
        "robust": mc.run_indices(check, model=robust["model"])["impact_downrange_m"] - target,
    }
    std = {k: float(np.std(m)) for k, m in miss.items()}
    # Both hit the target on average ...
    for k, m in miss.items():
        assert abs(float(np.mean(m))) < 0.3 * std[k], (k, float(np.mean(m)), std[k])
    # ... and the robust law flies with less drag and a far tighter cloud.
    assert robust["values"]["vehicle.aero.cd"] < 0.5 * TRUE_CD, robust["values"]
    assert std["robust"] < 0.5 * std["nominal"], std
    assert robust["loss"] < 0.5 * robust["initial_loss"]


# --- failed flights, zero spread, resampled batches -----------------------------------------


def test_a_failed_nominal_flight_stops_the_run(truth):
    # 8 steps end the flight before its impact (status max_steps): its outcomes are finite
    # but are not the flight's (before: the truncated flight was tuned, without a word).
    mc = _campaign(0.45).replace(max_steps=8)
    tuner = Tuner(mc, [Parameter("vehicle.aero.cd", "positive")], _terms(truth))
    with pytest.raises(TuningError, match="step 0: the loss is nan"):
        tuner.run(steps=2, progress=False)


def test_robust_batches_leave_failed_samples_out_and_need_no_spread(truth):
    import optax

    from launchjax.dispersions import Dispersion, Normal, Occurrence

    # The mass dispersion moves the range; one sample in four (about) spins at 300 rad/s and
    # runs out of steps (status max_steps: a failed flight, with finite derivatives).
    spec = DispersionSet(
        [
            Dispersion("mass", "y0.m", Normal(0.2), mode="relative"),
            Dispersion("spin", "y0.w_b[0]", Occurrence(0.75, 0.0, 0.0, otherwise=300.0)),
        ]
    )
    mc = _dispersed(spec, seed=5)
    params = [Parameter("vehicle.aero.cd", "positive")]
    terms = [Target("impact_downrange_m", truth[0], scale=100.0)]
    idx = jnp.arange(8, dtype=jnp.uint32)
    flown = mc.run_indices(np.arange(8))
    ok = flown["status"] == 0
    assert 0 < ok.sum() < 8
    miss = ((flown["impact_downrange_m"][ok] - truth[0]) / 100.0) ** 2
    # (The other aggregates' masks, and mean + k std at zero spread, are checked on given
    # losses: `test_robust_aggregates_of_a_batch_with_failed_samples`.)
    tuner = Tuner(mc, params, terms, samples=8, aggregate="mean")
    value, grad = tuner._grad(jnp.zeros(1), idx)
    assert float(value) == pytest.approx(float(miss.mean()), rel=1e-9)
    assert np.all(np.isfinite(np.asarray(grad)))
    # A batch drawn afresh at each step: the result is the last iterate (here the start:
    # plain SGD at rate 0) and its loss on the next batch, not the luckiest batch's loss.
    tuner.resample = True  # (the same loss program: resampling only picks the indices)
    out = tuner.run(steps=4, optimizer=optax.sgd(0.0), progress=False)
    assert out["values"]["vehicle.aero.cd"] == pytest.approx(TRUE_CD, rel=1e-12)
    final = float(tuner._grad(jnp.zeros(1), tuner._indices(4))[0])
    assert out["loss"] == pytest.approx(final, rel=1e-12)
    losses = [h["loss"] for h in out["history"]]
    assert len(set(losses)) > 1  # the batches differ


def test_robust_aggregates_of_a_batch_with_failed_samples():
    """mean, mean + k std and CVaR over the samples that flew (NaN: failed), against numpy."""
    from launchjax.tuning import aggregate_losses, cvar_count

    # CVaR's count is ceil(alpha n): at least the alpha fraction (round() gave 2 of 10 at
    # alpha = 0.25), and 0.1 * 30 = 3.0000000000000004 is 3.
    counts = [cvar_count(a, n) for a, n in ((0.25, 10), (0.1, 30), (0.3, 8), (1e-3, 8))]
    assert counts == [3, 3, 3, 1]
    losses = np.array([4.0, np.nan, 1.0, 9.0, 2.0, np.nan, 7.0, 3.0])
    flew = losses[np.isfinite(losses)]
    agg = jax.jit(aggregate_losses, static_argnames=("aggregate", "k", "alpha"))
    assert float(agg(losses, "mean")) == pytest.approx(flew.mean(), rel=1e-15)
    assert float(agg(losses, "mean_std", k=2.0)) == pytest.approx(
        flew.mean() + 2.0 * flew.std(), rel=1e-14
    )
    assert float(agg(losses, "cvar", alpha=0.3)) == pytest.approx(np.mean([9.0, 7.0, 4.0]))
    # More failed samples than the tail's count allows: NaN, and so the run stops.
    assert np.isnan(agg(np.array([1.0, np.nan, np.nan, np.nan]), "cvar", alpha=0.5))
    # The derivatives: none through a failed sample, and mean + k std's finite at zero spread
    # (every sample alike; sqrt's is infinite there).
    grad = jax.grad(lambda x: aggregate_losses(x, "cvar", alpha=0.3))(jnp.asarray(losses))
    np.testing.assert_array_equal(grad, np.where(np.isin(losses, [9.0, 7.0, 4.0]), 1 / 3, 0.0))
    grad = jax.grad(lambda x: aggregate_losses(x, "mean_std", k=2.0))(jnp.asarray(losses))
    want = (1 + 2.0 * (flew - flew.mean()) / flew.std()) / flew.size
    np.testing.assert_allclose(grad[np.isfinite(losses)], want, rtol=1e-12)
    assert np.all(grad[~np.isfinite(losses)] == 0.0)
    same = jnp.array([2.0, 2.0, np.nan, 2.0])
    grad = jax.grad(lambda x: aggregate_losses(x, "mean_std", k=1.0))(same)
    np.testing.assert_array_equal(grad, [1 / 3, 1 / 3, 0.0, 1 / 3])
