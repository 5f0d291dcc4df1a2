"""Write notebooks/03_tuning.ipynb (unexecuted) from the cells below.

    .venv/bin/python tools/make_tuning_notebook.py

The notebook is kept as this script so that its code is reviewed and linted as code; the tests
execute the written notebook (tests/test_notebooks.py).
"""

from __future__ import annotations

import pathlib

import nbformat

CELLS = [
    (
        "md",
        """# Tuning a control law by gradient, then checking it by Monte Carlo

The default Falcon 9 FT ascent (`falcon9_ft`) flies a gravity turn started by a pitch kick and
tracked by a PD attitude controller that steers the engine gimbal (δ, κ). Here a 25 m/s
crosswind from the north blows across its eastward ascent, and four numbers are tuned so that
the vehicle burns out at 100 km while keeping the aerodynamic load q̄·α below 80 kPa·deg and
the gimbal motion small:

* the pitch-kick angle and the kick time (the pitch program),
* the attitude-loop bandwidth ω_n at the two knots of its schedule (at lift-off, and from
  1 s on: the flight's), the controller gains.

Each optimiser step flies the closed-loop 6DOF ascent and differentiates the loss through the
whole solve (diffrax; forward mode, which for four parameters is cheaper than reverse mode,
as the file says): the kick time moves a discontinuity of the command and the burnout altitude
is read at an event, both differentiated exactly.

The problem is the built-in file `launchjax/data/tuning/falcon9_ft_crosswind.toml`, what
`launchjax tune` runs. `LAUNCHJAX_TUNE_STEPS` sets the number of optimiser steps (100 by
default) and `LAUNCHJAX_MC_SAMPLES` the size of the Monte Carlo check (256); the tests run a
few of each. Compiling the gradient takes about a minute on a laptop CPU.""",
    ),
    (
        "code",
        """import os
import time

import equinox as eqx
import matplotlib.pyplot as plt
import numpy as np

import launchjax
from launchjax.cli import builtin_files
from launchjax.tuning import apply_parameters
from launchjax.tuning_config import load_tuning

STEPS = int(os.environ.get("LAUNCHJAX_TUNE_STEPS", "100"))
N = int(os.environ.get("LAUNCHJAX_MC_SAMPLES", "256"))
path = builtin_files("tuning")["falcon9_ft_crosswind"]
tuner, options = load_tuning(path)
print(path.read_text())""",
    ),
    (
        "md",
        """## The problem

`tuner.params` are the tuned leaves of the flight model, each by its path (as dispersions
are) with a reparametrisation: the optimiser moves an unconstrained `u` (0 at the start),
`bounded` maps it into [lo, hi] through a sigmoid, `positive` through an exponential.
`tuner.terms` are the loss terms, each dimensionless: `Target` ((y − target)/scale)²,
`Limit` a one-sided softplus penalty, `PathIntegral` the mean of (channel/scale)² along the
flight. Outcome names are the Monte Carlo summary columns (SI units in their names).""",
    ),
    (
        "code",
        """for p in tuner.params:
    bounds = f" in [{p.lo}, {p.hi}]" if p.transform == "bounded" else ""
    print(f"{p.path:45s} {p.transform:8s}{bounds}")
for t in tuner.terms:
    print(t)

fly = eqx.filter_jit(tuner.mc.fly)  # one flight: (summary, histories), compiled once
start = time.perf_counter()
before, hist_before = fly(tuner.mc.model)
print(f"untuned flight (compiled and flown in {time.perf_counter() - start:.1f} s):")
to_kpa_deg = np.degrees(1.0) / 1e3  # Pa rad -> kPa deg
print(f"  burnout altitude {float(before['cutoff_altitude_m']) / 1e3:.2f} km (target 100 km)")
qa = float(before["max_qbar_alpha_pa_rad"]) * to_kpa_deg
print(f"  max q-alpha      {qa:.1f} kPa deg (limit 80)")""",
    ),
    (
        "md",
        """## Tune

`tuner.run` minimises with Adam (learning rate 0.05 decaying 10× over the run; any optax
optimiser can be passed as `optimizer=`). Its history holds the loss, the gradient norm, the
parameter values and the seconds of every step; the first step includes the compilation.""",
    ),
    (
        "code",
        """start = time.perf_counter()
result = tuner.run(steps=STEPS, optimizer=options["optimizer"], progress=False)
wall = time.perf_counter() - start
history = result["history"]
first = history[0]["seconds"]
later = np.median([h["seconds"] for h in history[1:]]) if STEPS > 1 else float("nan")
print(f"{STEPS} steps in {wall:.1f} s: the first {first:.1f} s (compiling), then {later:.2f} s")
print(f"loss {result['initial_loss']:.4g} -> {result['loss']:.4g}")
start_values = tuner.values(np.zeros(len(tuner.params)))
for name, value in result["values"].items():
    print(f"  {name:45s} {start_values[name]:9.4f} -> {value:9.4f}")""",
    ),
    (
        "code",
        """fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
steps = [h["step"] for h in history]
ax[0].semilogy(steps, [h["loss"] for h in history])
ax[0].set(xlabel="step", ylabel="loss", title="loss")
ax[1].semilogy(steps, [h["grad_norm"] for h in history])
ax[1].set(xlabel="step", ylabel="|grad|", title="gradient norm")
fig.tight_layout()""",
    ),
    (
        "md",
        """## The tuned flight in the crosswind

The same compiled flight, with the tuned values (`tuning.apply_parameters` sets them by
path; `result["model"]` is the tuned model too).""",
    ),
    (
        "code",
        """after, hist_after = fly(result["model"])
for label, s in (("untuned", before), ("tuned", after)):
    print(
        f"{label:8s} burnout {float(s['cutoff_altitude_m']) / 1e3:7.2f} km, "
        f"max q-alpha {float(s['max_qbar_alpha_pa_rad']) * to_kpa_deg:6.1f} kPa deg, "
        f"max gimbal {np.degrees(float(s['max_gimbal_rad'])):.3f} deg"
    )
ts = tuner.mc.ts
fig, ax = plt.subplots(1, 3, figsize=(13, 3.5))
for label, h in (("untuned", hist_before), ("tuned", hist_after)):
    ax[0].plot(ts, np.asarray(h["altitude_m"]) / 1e3, label=label)
    ax[1].plot(ts, np.degrees(np.asarray(h["gimbal_delta_rad"])), label=label)
    ax[2].plot(ts, np.asarray(h["qbar_alpha_pa_rad"]) * to_kpa_deg, label=label)
ax[0].set(xlabel="t [s]", ylabel="altitude [km]")
ax[1].set(xlabel="t [s]", ylabel="gimbal delta [deg]")
ax[2].axhline(80.0, color="k", ls=":", label="limit")
ax[2].set(xlabel="t [s]", ylabel="q-bar alpha_t [kPa deg]")
for a in ax:
    a.legend()
fig.tight_layout()""",
    ),
    (
        "md",
        """## Check the tuned law by Monte Carlo

The tuning saw one flight in one wind. The built-in campaign `falcon9_ft` disperses engine
performance, masses, CG, inertia, aerodynamics, thrust misalignment, the wind profile
(strength and direction), the launch azimuth and the pad alignment, with a 1 % engine out.
`run_indices(..., model=...)` flies the same samples (same draws) with the untuned and the
tuned gains through one compiled program.""",
    ),
    (
        "code",
        """campaign = launchjax.load_campaign("falcon9_ft")
tuned_model = apply_parameters(campaign.model, result["values"])
chunk = min(N, 256)
samples = np.arange(N)
start = time.perf_counter()
untuned_mc = campaign.run_indices(samples, chunk=chunk)
tuned_mc = campaign.run_indices(samples, chunk=chunk, model=tuned_model)
print(f"2 x {N} dispersed flights in {time.perf_counter() - start:.1f} s (compilation included)")
rows = []
for label, cols in (("untuned", untuned_mc), ("tuned", tuned_mc)):
    ok = cols["status"] == 0
    alt = cols["cutoff_altitude_m"][ok] / 1e3
    qa = cols["max_qbar_alpha_pa_rad"][ok] * to_kpa_deg
    rows.append((label, ok.mean(), alt.mean(), alt.std(), np.percentile(qa, 99.865), qa.max()))
    print(
        f"{label:8s} ok {ok.mean():6.1%}  burnout {alt.mean():6.1f} +- {alt.std():4.1f} km  "
        f"q-alpha 99.865 % {rows[-1][4]:6.1f} kPa deg, max {rows[-1][5]:6.1f}"
    )""",
    ),
    (
        "code",
        """fig, ax = plt.subplots(1, 2, figsize=(10, 3.5))
for label, cols in (("untuned", untuned_mc), ("tuned", tuned_mc)):
    ok = cols["status"] == 0
    ax[0].hist(cols["cutoff_altitude_m"][ok] / 1e3, bins=30, alpha=0.6, label=label)
    ax[1].hist(cols["max_qbar_alpha_pa_rad"][ok] * to_kpa_deg, bins=30, alpha=0.6, label=label)
ax[0].axvline(100.0, color="k", ls=":")
ax[0].set(xlabel="burnout altitude [km]", ylabel="samples")
ax[1].axvline(80.0, color="k", ls=":")
ax[1].set(xlabel="max q-bar alpha_t [kPa deg]")
for a in ax:
    a.legend()
fig.tight_layout()""",
    ),
    (
        "md",
        """The tuned law is checked, not trusted: the tuning targeted one crosswind, the campaign
flies a cloud of winds and vehicles. A sanity check (the notebook stops here if it fails):
the tuning cut the loss, the tuned flight burns out near 100 km, and most dispersed flights
of both laws fly.""",
    ),
    (
        "code",
        """assert result["loss"] < result["initial_loss"]
if STEPS >= 50:
    assert result["loss"] < 0.1 * result["initial_loss"]
    assert abs(float(after["cutoff_altitude_m"]) - 100e3) < 2e3
assert (untuned_mc["status"] == 0).mean() >= 0.5 and (tuned_mc["status"] == 0).mean() >= 0.5
print("checks passed")""",
    ),
    (
        "md",
        """## Further

* Robust tuning: `Tuner(mc, params, terms, samples=32, aggregate="mean_std", k=1)` (or
  `"cvar"`) averages the loss over dispersed flights of a campaign with dispersions (the
  `[tune] samples` key of a tuning file).
* `launchjax tune FILE -o DIR` writes `params.json`, which `launchjax run --params` and
  `launchjax montecarlo --params` fly.
* `launchjax.sensitivity.linearize(mc, outcomes)` gives the Jacobian of outcomes w.r.t. the
  dispersed quantities and the linear covariance of the outcomes, one forward-mode pass.""",
    ),
]


def main() -> None:
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3"}
    nb.cells = [
        nbformat.v4.new_markdown_cell(src) if kind == "md" else nbformat.v4.new_code_cell(src)
        for kind, src in CELLS
    ]
    out = pathlib.Path(__file__).parents[1] / "notebooks" / "03_tuning.ipynb"
    nbformat.write(nb, out)
    print(out)


if __name__ == "__main__":
    main()
