"""Tuning a deliberately detuned attitude controller recovers the known-good one.

The small problem: the first 40 s of the Falcon 9 FT ascent in the built-in 25 m/s crosswind
(lift-off, tower clear, the pitch kick at 8 s), with the scenario's attitude loop
(omega_n = 2 rad/s, zeta = 0.7 from t = 1 s on) as the known-good law. Its angle-of-attack
and sideslip histories are the reference: the quasi-steady attitude error in the crosswind
goes as 1 / omega_n^2 and the lag behind the kick as zeta / omega_n, so both gains show in
them. The controller is detuned to half the bandwidth and less than half the damping
(1 rad/s, 0.3), and `Track` terms on the two histories bring it back, with forward-mode
gradients (two parameters) and optax's L-BFGS without a line search (any optax optimiser
goes into `Tuner.run`).
"""

from __future__ import annotations

import equinox as eqx
import numpy as np
import optax
import pytest

from launchjax.cli import builtin_files
from launchjax.tuning import Parameter, Track, Tuner, apply_parameters
from launchjax.tuning_config import load_tuning

GAINS = ["vehicle.command.omega_n.values[1]", "vehicle.command.zeta.values[1]"]
KNOWN_GOOD = {GAINS[0]: 2.0, GAINS[1]: 0.7}  # the falcon9_ft scenario's [vehicle.control]
DETUNED = {GAINS[0]: 1.0, GAINS[1]: 0.3}
CHANNELS = ["alpha_rad", "beta_rad"]


def _campaign(model):
    base, _ = load_tuning(builtin_files("tuning")["falcon9_ft_crosswind"])
    return base.mc.replace(
        model=model if model is not None else base.mc.model,
        t1=40.0,
        ts=np.arange(0.0, 40.001, 0.5),
        max_steps=400,
        history_channels=CHANNELS,
    )


@pytest.mark.slow  # compiles a flight and a forward-mode gradient of the closed-loop ascent
def test_detuned_attitude_controller_is_tuned_back_to_the_known_good_gains():
    good = _campaign(None)
    assert {p: Parameter(p).check(good.model, p)[0] for p in GAINS} == KNOWN_GOOD
    _, hist = eqx.filter_jit(good.fly)(good.model)
    terms = []
    for channel in CHANNELS:
        reference = np.asarray(hist[channel])
        assert np.all(np.isfinite(reference))
        # Residuals at 1 % of the channel's peak (alpha ~0.7 deg in the kick, beta ~ the wind's).
        terms.append(Track(channel, reference, scale=1e-2 * np.abs(reference).max()))

    detuned = _campaign(apply_parameters(good.model, DETUNED))
    tuner = Tuner(detuned, [Parameter(p, "positive") for p in GAINS], terms, adjoint="forward")
    result = tuner.run(steps=30, optimizer=optax.lbfgs(0.5, linesearch=None), progress=False)

    # Measured: 18.5 -> 3.4e-9; omega_n 2.00003, zeta 0.70001.
    assert result["initial_loss"] > 10.0
    assert result["loss"] < 1e-7
    for path, value in result["values"].items():
        assert value == pytest.approx(KNOWN_GOOD[path], rel=2e-3), (path, result["values"])
