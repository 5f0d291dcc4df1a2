"""`launchjax.threads`: the size of XLA's CPU thread pool, set when launchjax is imported.

Each case runs in a fresh interpreter, because the pool is made once per process, when JAX
creates its CPU client, with one thread per core the process may then run on. The speed-up is
measured in `launchjax.threads`' docstring and the benchmarks, not here.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest

from launchjax import threads

ROOT = pathlib.Path(__file__).resolve().parents[1]

needs_affinity = pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity") or len(os.sched_getaffinity(0)) < 2,
    reason="needs os.sched_setaffinity and at least 2 cores",
)

PROBE = """
import dataclasses, os
from jax._src import xla_bridge as xb
seen = []  # the cores the process may run on when JAX creates its CPU client
cpu = xb._backend_factories["cpu"]
def factory(*args, **kwargs):
    seen.append(len(os.sched_getaffinity(0)))
    return cpu.factory(*args, **kwargs)
xb._backend_factories["cpu"] = dataclasses.replace(cpu, factory=factory)
{before}
import launchjax, jax, jax.numpy as jnp
jax.block_until_ready(jax.jit(lambda x: x + 1)(jnp.ones(4)))
masks = {{frozenset(os.sched_getaffinity(int(t))) for t in os.listdir("/proc/self/task")}}
print(seen[0], masks == {{frozenset(os.sched_getaffinity(0))}}, len(os.sched_getaffinity(0)))
"""
"""The pool is sized from the cores available when the client is made: the probe records
that number, whether every thread of the process may afterwards run on every core the process
has, and that number of cores."""


def _probe(before: str = "", **env) -> tuple[int, bool, int]:
    base = {k: v for k, v in os.environ.items() if k != threads.ENV_VAR}
    proc = subprocess.run(
        [sys.executable, "-c", PROBE.format(before=before)],
        env=base | env,
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    pool, same, cpus = proc.stdout.split()
    return int(pool), same == "True", int(cpus)


@needs_affinity
def test_one_pool_thread_by_default_and_every_thread_may_use_every_core():
    cpus = len(os.sched_getaffinity(0))
    assert _probe() == (1, True, cpus)  # no thread stays on the core the pool was made on
    assert _probe(**{threads.ENV_VAR: "2"}) == (2, True, cpus)
    assert _probe(**{threads.ENV_VAR: "0"}) == (cpus, True, cpus)  # JAX's own choice


@needs_affinity
def test_nothing_changes_when_jax_made_its_client_first():
    cpus = len(os.sched_getaffinity(0))
    assert _probe(before="import jax; jax.devices()") == (cpus, True, cpus)


@pytest.mark.parametrize("value", ["-1", "two", "1.5"])
def test_bad_environment_value_names_the_variable(monkeypatch, value):
    monkeypatch.setenv(threads.ENV_VAR, value)
    with pytest.raises(ValueError, match=f"{threads.ENV_VAR}=.*integer >= 0"):
        threads.configure()


@pytest.mark.parametrize("value", [-2, 1.0, True])
def test_bad_argument_is_refused(value):
    with pytest.raises(ValueError, match="threads=.*integer >= 0"):
        threads.configure(value)


def test_nothing_to_do_once_the_client_exists():
    import jax

    jax.devices()
    assert threads.configure(1) is None
    assert threads.configure(0) is None
