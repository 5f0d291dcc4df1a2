"""`launchjax.xla_flags`: the XLA flags JAX's CPU client is made with when launchjax is imported.

XLA reads ``XLA_FLAGS`` once per process, when the client is made, so the cases that import
launchjax run in fresh interpreters (with the persistent compilation cache off, so that each
compiles for itself). Whether each flag is in force shows in the compiled program:

- the older CPU kernel generator: XLA's fusion emitters wrap a lone reduce-window (a
  cumulative sum) into a fusion of its own (``wrapped_reduce-window``), the older emitter
  compiles it as it is;
- loops as one function: a loop whose iteration accesses more than XLA's default 1024 bytes
  (here 8 kB) is hoisted into a call marked ``xla_cpu_small_call`` only with launchjax's
  threshold;
- no YNNPACK: a 3 x 3 by 3 x 10 matrix product is a ``kCustom`` (YNNPACK) fusion by default.

The compile-time and speed effects are measured in the module's docstring and the benchmarks,
not here.
"""

from __future__ import annotations

import ast
import os
import pathlib
import subprocess
import sys

import pytest

from launchjax import xla_flags

ROOT = pathlib.Path(__file__).resolve().parents[1]
FLAG = "xla_cpu_use_fusion_emitters"

PROBE = """
import os
import launchjax, jax, jax.numpy as jnp
text = jax.jit(jnp.cumsum).lower(jnp.ones(8)).compile().as_text()
loop = jax.jit(lambda x: jax.lax.fori_loop(0, 9, lambda i, c: c + jnp.sin(c), x))
hoisted = "xla_cpu_small_call" in loop.lower(jnp.ones(1000)).compile().as_text()
dot = jax.jit(jnp.matmul).lower(jnp.ones((3, 3)), jnp.ones((3, 10))).compile().as_text()
print(repr(os.environ.get("XLA_FLAGS")), "wrapped_reduce-window" in text, hoisted,
      "kind=kCustom" in dot)
"""
"""XLA_FLAGS after the import (None: unset), whether XLA's fusion emitters compiled, whether an
8 kB loop became one function, and whether a small matrix product went to YNNPACK."""

needs_tested_jaxlib = pytest.mark.skipif(
    xla_flags._jaxlib_version() not in xla_flags.TESTED_JAXLIB,
    reason="launchjax sets no XLA flags for this jaxlib",
)


def _probe(xla: str | None) -> tuple[str | None, bool, bool, bool]:
    drop = ("XLA_FLAGS", "JAX_COMPILATION_CACHE_DIR")
    env = {k: v for k, v in os.environ.items() if k not in drop} | {"LAUNCHJAX_CACHE_DIR": "off"}
    if xla is not None:
        env["XLA_FLAGS"] = xla
    proc = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    flags, *answers = proc.stdout.rsplit(" ", 3)
    wrapped, hoisted, ynn = (a.strip() == "True" for a in answers)
    return ast.literal_eval(flags), wrapped, hoisted, ynn  # a repr'd str (or None)


@needs_tested_jaxlib
def test_xla_uses_the_flags_and_the_variable_is_restored():
    flags, wrapped, hoisted, ynn = _probe(None)
    assert flags is None  # subprocesses inherit no flag they did not ask for
    assert not wrapped and hoisted and not ynn
    flags, wrapped, hoisted, ynn = _probe("--xla_backend_optimization_level=0")  # the user's kept
    assert flags == "--xla_backend_optimization_level=0"
    assert not wrapped and hoisted and not ynn


@needs_tested_jaxlib
def test_a_flag_the_user_named_is_left_alone():
    flags, wrapped, hoisted, ynn = _probe(f"--{FLAG}=true")
    assert flags == f"--{FLAG}=true" and wrapped and hoisted and not ynn  # XLA's emitters
    own = "--xla_cpu_experimental_ynn_fusion_type=dot"  # (XLA's default)
    assert _probe(own) == (own, False, True, True)
    # backend options of the user's own replace launchjax's: XLA's default loop threshold
    own = "--xla_backend_extra_options=xla_cpu_disable_loop_unrolling"
    assert _probe(own) == (own, False, False, False)
    own = f"--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold={2**20}"
    assert _probe(own)[2]  # the threshold named there is XLA's


def test_nothing_is_set_for_an_untried_jaxlib(monkeypatch):
    monkeypatch.setattr(xla_flags, "_jaxlib_version", lambda: (99, 0))
    environ = {"XLA_FLAGS": "--xla_backend_optimization_level=0"}
    with xla_flags.applied(environ) as added:
        assert added == [] and environ == {"XLA_FLAGS": "--xla_backend_optimization_level=0"}
    assert environ == {"XLA_FLAGS": "--xla_backend_optimization_level=0"}


def test_nothing_is_set_once_the_backends_exist(monkeypatch):
    import jax

    jax.devices()  # this process's client exists: XLA has read its flags
    monkeypatch.setattr(xla_flags, "_jaxlib_version", lambda: xla_flags.TESTED_JAXLIB[0])
    environ: dict = {}
    with xla_flags.applied(environ) as added:
        assert added == [] and environ == {}
    assert environ == {}


def test_the_flag_is_set_inside_and_the_variable_restored_after(monkeypatch):
    from jax._src import xla_bridge

    monkeypatch.setattr(xla_flags, "_jaxlib_version", lambda: xla_flags.TESTED_JAXLIB[0])
    monkeypatch.setattr(xla_bridge, "backends_are_initialized", lambda: False)
    monkeypatch.setattr(xla_flags, "_added", xla_flags._added)  # applied() records its flags
    for before in ({}, {"XLA_FLAGS": "--xla_backend_optimization_level=0"}):
        environ = dict(before)
        with xla_flags.applied(environ) as added:  # (this process's client exists already)
            assert added == [f"--{name}={value}" for name, value in xla_flags.FLAGS.items()]
            assert environ["XLA_FLAGS"].split() == before.get("XLA_FLAGS", "").split() + added
        assert environ == before and xla_flags.added() == tuple(added)
        assert xla_flags.cache_tag().startswith("xla-")
        environ = {"XLA_FLAGS": f"--{FLAG}=true"}  # named by the user: left alone
        assert xla_flags.flags_to_add(environ) == added[1:]
        environ["XLA_FLAGS"] += " --xla_backend_extra_options=xla_cpu_disable_loop_unrolling"
        environ["XLA_FLAGS"] += " --xla_cpu_experimental_ynn_fusion_type=dot"
        assert xla_flags.flags_to_add(environ) == []


def test_jaxlib_version_is_major_minor():
    version = xla_flags._jaxlib_version()
    assert len(version) == 2 and all(isinstance(v, int) for v in version)


def _primitives(jaxpr, inside_loop=False, found=None):
    """(primitive name, inside a scan/while body) of every equation, sub-jaxprs included."""
    from jax.extend.core import jaxprs_in_params

    found = set() if found is None else found
    for eqn in jaxpr.eqns:
        found.add((eqn.primitive.name, inside_loop))
        loop = inside_loop or eqn.primitive.name in ("scan", "while")
        for sub in jaxprs_in_params(eqn.params):
            _primitives(sub, loop, found)
    return found


def test_no_sort_in_a_flight_or_a_monte_carlo_chunk():
    # XLA compiles a loop whole only without a sort in it (see the module): the jump times
    # are sorted by comparisons (`_solve.sort_by_rank`), not by XLA's sort, so that neither
    # the flight's loops nor a Monte Carlo chunk's loop over its samples (`jax.lax.map`, each
    # sample with its own jump times) holds one (`_solve.SortedJumps.of`).
    import diffrax
    import jax
    import jax.numpy as jnp
    import numpy as np

    import launchjax
    from launchjax._solve import SortedJumps as _SortedJumps
    from launchjax._solve import sort_by_rank
    from launchjax.cli import builtin_scenarios

    ts = jnp.array([3.0, 1.0, 2.0, 1.0, jnp.inf])
    pid = diffrax.PIDController(rtol=1e-3, atol=1e-6)
    for direction in (1, -1):
        ours = _SortedJumps.of(pid, ts).wrap(jnp.asarray(direction)).jump_ts
        theirs = diffrax.ClipStepSizeController(pid, jump_ts=ts).wrap(direction).jump_ts
        assert list(ours) == list(theirs)
    rng = np.random.default_rng(0)
    for n in (1, 2, 14, 33):
        x = rng.choice([-1.0, 0.0, 2.5, 2.5, np.inf, -np.inf, np.nan], size=n)
        assert np.array_equal(sort_by_rank(jnp.asarray(x)), np.sort(x), equal_nan=True)
        x = rng.normal(size=n)
        assert np.array_equal(sort_by_rank(jnp.asarray(x)), np.sort(x))
    sc = launchjax.load_scenario(builtin_scenarios()["falcon9_ft"])
    jaxpr = jax.make_jaxpr(lambda y0: launchjax.simulate(sc.vehicle, sc.env, y0, **sc.options()))
    found = _primitives(jaxpr(sc.y0).jaxpr)
    assert ("sort", True) not in found and ("sort", False) not in found
    assert ("scan", False) in found or ("while", False) in found
    mc = launchjax.load_campaign("falcon9_ft")
    chunk = jax.make_jaxpr(lambda idx: mc.over_samples(lambda i: mc.sample(mc.model, i), idx))
    found = _primitives(chunk(jnp.zeros(2, dtype=jnp.uint32)).jaxpr)
    assert ("sort", True) not in found
    assert ("scan", False) in found or ("while", False) in found
