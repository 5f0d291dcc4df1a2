"""`launchjax.cache`: where the persistent compilation cache lives, how it is switched off, and
the EQX_ON_ERROR default that lets launchjax's programs into it.

That a flight is actually stored and loaded by a second process is checked by the
single_flight benchmark's smoke run (tests/test_benchmarks.py: `warm_cache_hits >= 1`).
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

from launchjax import cache, xla_flags


def test_cache_dir_resolution(monkeypatch, tmp_path):
    monkeypatch.delenv(cache.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache.cache_dir() == tmp_path / "launchjax" / "jax"
    monkeypatch.setenv(cache.ENV_VAR, str(tmp_path / "mine"))
    assert cache.cache_dir() == tmp_path / "mine"
    assert cache.cache_dir(tmp_path / "arg") == tmp_path / "arg"  # an argument wins
    for off in ("off", "OFF", "0", "none", ""):
        monkeypatch.setenv(cache.ENV_VAR, off)
        assert cache.cache_dir() is None
    assert cache.cache_dir("off") is None


def test_switched_off_cache_changes_nothing(monkeypatch):
    import jax

    monkeypatch.setenv(cache.ENV_VAR, "off")
    before = jax.config.jax_compilation_cache_dir
    assert cache.enable_compilation_cache() is None
    assert jax.config.jax_compilation_cache_dir == before


def _python(code: str, **env) -> str:
    base = {k: v for k, v in os.environ.items() if k not in ("EQX_ON_ERROR", cache.ENV_VAR)}
    root = pathlib.Path(__file__).resolve().parents[1]
    proc = subprocess.run(
        [sys.executable, "-c", code],
        env=base | env,
        cwd=root,
        capture_output=True,
        text=True,
        check=True,
    )
    return proc.stdout.strip()


PROBE = """
import warnings
{imports}
import jax, jax.numpy as jnp, equinox as eqx
f = jax.jit(lambda x: eqx.error_if(x, x > 0, "positive"))
try:
    print(float(f(jnp.array(1.0))))
except Exception:
    print("raise")
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    d = launchjax.enable_compilation_cache({path!r})
c = jax.config
print(d, c.jax_compilation_cache_dir, c.jax_persistent_cache_min_compile_time_secs)
print(any("EQX_ON_ERROR=raise" in str(w.message) for w in caught))
print(launchjax.xla_flags.cache_tag() or "-")
print(launchjax.programs.store_dir())
"""
"""A failing `eqx.error_if` under jit returns NaN (EQX_ON_ERROR=nan) or raises; then the cache
is switched on, with a warning when the checks raise; last the subdirectory of the process's
XLA flags ("-": none); then where flights' lowered programs are stored (None: not stored, as
when the checks are host callbacks)."""

TAG = xla_flags.cache_tag() or "-"
"""This process's: conftest imports launchjax first, as the probes do."""


def _tagged(d: pathlib.Path, tag: str) -> pathlib.Path:
    return d if tag == "-" else d / tag


def test_launchjax_first_checks_give_nan_and_the_cache_is_set(tmp_path):
    d = tmp_path / "c"
    out = _python(PROBE.format(imports="import launchjax", path=str(d))).splitlines()
    tagged = _tagged(d, TAG)
    assert out == ["nan", f"{tagged} {tagged} 0.0", "False", TAG, str(tagged / "programs")]
    assert tagged.is_dir() and (tagged.stat().st_mode & 0o777) == 0o700


def test_equinox_first_keeps_raise_and_warns(tmp_path):
    d = tmp_path / "c"
    out = _python(PROBE.format(imports="import equinox, launchjax", path=str(d))).splitlines()
    tagged = _tagged(d, TAG)
    assert out == ["raise", f"{tagged} {tagged} 0.0", "True", TAG, "None"]


def test_programs_compiled_without_launchjax_flags_are_kept_apart(tmp_path):
    # JAX's client made before launchjax was imported: none of its flags (its cache key
    # would not tell the two kinds of executable apart), so the directory as given
    d = tmp_path / "c"
    imports = "import jax; jax.devices(); import launchjax"
    out = _python(PROBE.format(imports=imports, path=str(d))).splitlines()
    assert out == ["nan", f"{d} {d} 0.0", "False", "-", str(d / "programs")]
    if xla_flags._jaxlib_version() in xla_flags.TESTED_JAXLIB:
        assert TAG.startswith("xla-")  # a process with the flags has its own subdirectory


def test_the_environment_variable_switches_the_cache_on_at_import(tmp_path):
    d = tmp_path / "from-env"
    code = "import launchjax, jax; print(jax.config.jax_compilation_cache_dir)"
    assert _python(code, LAUNCHJAX_CACHE_DIR=str(d)) == str(_tagged(d, TAG))
    assert _python(code, LAUNCHJAX_CACHE_DIR="off") == "None"
    assert _python(code) == "None"  # unset: only the `launchjax` command switches it on
