"""The built-in tuning problem's loss (Falcon 9 FT ascent in a crosswind: burnout altitude
target, q-alpha limit, gimbal effort) differentiated through the closed-loop 6DOF flight,
w.r.t. parameters that move event times and discontinuities: the kick time (a jump of the
commanded attitude), the engine mass flow (the burnout event), the kick angle and the
attitude-loop bandwidth, against central finite differences of the same solve.

The solve is flown at 1e-3 x the default tolerances: at the campaign's looser ones the
finite differences see the derivative of the discretisation error (diffrax differentiates
the steps taken, not how their sizes move with the parameters) and not only the flight's
(at 1e-2 x the bandwidth's best agreement was 1.7e-5, the noise floor of that tolerance).
"""

from __future__ import annotations

import numpy as np
import pytest

import launchjax
from launchjax.cli import builtin_files
from launchjax.tuning import Parameter, Tuner
from launchjax.tuning_config import load_tuning

PARAMS = [
    Parameter("vehicle.command.guidance.kick_time", "linear", scale=1.0),  # [s]
    Parameter("vehicle.stages[0].engine.mass_flow", "linear", scale=2.8),  # 1 % [kg/s]
    Parameter("vehicle.command.guidance.kick_angle", "positive"),
    Parameter("vehicle.command.omega_n.values[1]", "positive"),
]


@pytest.fixture(scope="module")
def tuner():
    base, _ = load_tuning(builtin_files("tuning")["falcon9_ft_crosswind"])
    tight = base.mc.replace(tolerance=launchjax.Tolerance().scaled(1e-3), max_steps=16384)
    return Tuner(tight, PARAMS, base.terms)


@pytest.mark.slow  # compiles reverse mode through the closed-loop three-phase ascent
def test_loss_gradient_matches_central_differences_through_moving_events(tuner):
    value, grad = tuner.value_and_grad()
    grad = np.asarray(grad)
    assert np.all(np.isfinite(grad)) and np.all(grad != 0.0), grad
    # Physics of the sign: a later kick turns less and burns out higher, further above the
    # 100 km target (the start burns out at 105 km).
    assert grad[0] > 0.0
    assert float(value) == pytest.approx(tuner.loss(), rel=1e-12)
    errors = np.zeros((3, len(PARAMS)))
    for i, h in enumerate((1e-2, 1e-3, 1e-4)):
        for k in range(len(PARAMS)):
            e = np.zeros(len(PARAMS))
            e[k] = h
            fd = (tuner.loss(e) - tuner.loss(-e)) / (2 * h)
            errors[i, k] = abs(fd - grad[k]) / abs(grad[k])
    # A V-shaped sweep per parameter: truncation at large steps, solver noise at small ones.
    # Measured best: kick time 4.3e-7 (at 1e-3), mass flow 6.9e-9 (1e-2), kick angle 3.7e-8
    # (1e-4), bandwidth 2.1e-6 (1e-4) (the actuator with its knee limits; with the earlier
    # tanh limits: 2.6e-7, 1.2e-8, 7.2e-9, 3.1e-6; with Newton's event root finder instead
    # of Illinois: 4.0e-7, 1.3e-7, 9.5e-8, 5.2e-7).
    best = errors.min(axis=0)
    assert np.all(best < 1e-5), errors
