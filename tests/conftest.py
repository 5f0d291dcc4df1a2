"""Test-session settings, applied before anything imports JAX.

A fresh persistent compilation cache per test session (LAUNCHJAX_CACHE_DIR, inherited by
the pytest-xdist workers, the CLI subprocesses and the benchmark smoke runs; `launchjax`
commands switch it on, and so does this file for the tests' own processes): identical
programs compiled by several tests or processes are compiled once. It starts empty, so a
run never depends on an earlier one; the user's own cache is never touched.

The suite is bound by XLA compilation (hundreds of distinct programs, each run a few times),
so it compiles with LLVM's backend optimisation off: measured on the Falcon 9 ascent, compile
26.6 s -> 12.2 s and a warm flight 42 ms -> 63 ms. The benchmarks and users keep XLA's
default. The results agreed to round-off where compared, but need not: a `lax.cond` variant
of `LaunchVehicle.phase_end`, and later its lift-off condition on `flight_constants`, gave the
staging gradient 1e-4 off at this level only (2026-12-18), so that check runs under XLA's
default instead (`test_xla_default_optimisation.py`).
Subprocesses (the CLI tests, the notebook kernels, the benchmark smoke runs) inherit it
through the environment. Set XLA_FLAGS yourself to test with other flags (e.g. XLA_FLAGS=
for XLA's defaults).
"""

import os
import tempfile

os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")
os.environ.setdefault("LAUNCHJAX_CACHE_DIR", tempfile.mkdtemp(prefix="launchjax-test-cache-"))


def pytest_configure(config):
    import launchjax

    launchjax.enable_compilation_cache()  # $LAUNCHJAX_CACHE_DIR (or off, if set so)


# The longest files first (measured durations, 2026-12-25: the sum of each file's test
# times in a run of the suite): pytest-xdist (--dist loadfile) hands out whole files in
# collection order, so a long file collected last would leave one worker running alone at the
# end.
LONGEST_FIRST = [
    "test_replay_adjoint.py",  # 245 s
    "test_montecarlo.py",  # 174 s
    "test_tuning.py",  # 133 s
    "test_benchmarks.py",  # 113 s
    "test_simulate_batch_grad.py",  # 75 s
    "test_atmosphere.py",  # 71 s
    "test_simulate_analytic.py",
    "test_launch_vehicle.py",
    "test_notebooks.py",
    "test_guidance_control.py",
    "test_notebook_tuning.py",
    "test_readme.py",
    "test_tuning_falcon.py",
    "test_xla_default_optimisation.py",
    "test_montecarlo_cli.py",
    "test_tuning_recovery.py",
    "test_programs.py",
    "test_sensitivity.py",
]


def pytest_collection_modifyitems(config, items):
    rank = {name: k for k, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: order kept
