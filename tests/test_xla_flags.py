"""`launchjax.xla_flags`: the XLA flags set when launchjax is imported.

XLA reads ``XLA_FLAGS`` once per process, so the cases that import launchjax run in fresh
interpreters. Whether the older CPU kernel generator is in use shows in the compiled program:
XLA's fusion emitters wrap a lone reduce-window (a cumulative sum) into a fusion of its own
(``wrapped_reduce-window``), the older emitter compiles it as it is. The compile-time and
speed effects are measured in the module's docstring and the benchmarks, not here.
"""

from __future__ import annotations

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
print(repr(os.environ.get("XLA_FLAGS", "")), "wrapped_reduce-window" in text)
"""

needs_tested_jaxlib = pytest.mark.skipif(
    xla_flags._jaxlib_version() not in xla_flags.TESTED_JAXLIB,
    reason="launchjax sets no XLA flags for this jaxlib",
)


def _probe(xla: str | None) -> tuple[str, bool]:
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    if xla is not None:
        env["XLA_FLAGS"] = xla
    proc = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, cwd=ROOT, capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    flags, wrapped = proc.stdout.rsplit(" ", 1)
    return eval(flags), wrapped.strip() == "True"  # a repr'd str


@needs_tested_jaxlib
def test_import_adds_the_flag_and_xla_uses_the_older_emitter():
    flags, wrapped = _probe(None)
    assert flags == f"--{FLAG}=false" and not wrapped
    flags, wrapped = _probe("--xla_backend_optimization_level=0")  # the user's flags are kept
    assert flags == f"--xla_backend_optimization_level=0 --{FLAG}=false" and not wrapped


@needs_tested_jaxlib
def test_a_flag_the_user_named_is_left_alone():
    flags, wrapped = _probe(f"--{FLAG}=true")
    assert flags == f"--{FLAG}=true" and wrapped  # XLA's default emitters, as asked


def test_nothing_is_set_for_an_untried_jaxlib(monkeypatch):
    monkeypatch.setattr(xla_flags, "_jaxlib_version", lambda: (99, 0))
    environ = {"XLA_FLAGS": "--xla_backend_optimization_level=0"}
    assert xla_flags.configure(environ) == []
    assert environ == {"XLA_FLAGS": "--xla_backend_optimization_level=0"}


def test_nothing_is_set_once_the_backends_exist(monkeypatch):
    import jax

    jax.devices()  # this process's client exists: XLA has read its flags
    monkeypatch.setattr(xla_flags, "_jaxlib_version", lambda: xla_flags.TESTED_JAXLIB[0])
    environ: dict = {}
    assert xla_flags.configure(environ) == [] and environ == {}


def test_jaxlib_version_is_major_minor():
    version = xla_flags._jaxlib_version()
    assert len(version) == 2 and all(isinstance(v, int) for v in version)
