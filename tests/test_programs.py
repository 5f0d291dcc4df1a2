"""Stored lowered programs (`launchjax.programs`): the same flight as tracing it, named by
everything it depends on, loaded by another process, and never used where it could be wrong.

The test session's compilation cache is on (conftest), so `Scenario.simulate` stores programs
in every test; these tests check the store itself.
"""

import dataclasses
import json
import os
import subprocess
import sys
import warnings

import equinox as eqx
import jax
import numpy as np
import pytest

import launchjax
from launchjax import programs
from launchjax.cli import builtin_scenarios


@pytest.fixture(scope="module")
def nesc():
    return launchjax.load_scenario(builtin_scenarios()["nesc_06"])


_simulate_jit = eqx.filter_jit(launchjax.simulate)


def _traced(scenario):
    """The flight traced and compiled here (models included), for comparison."""
    return _simulate_jit(scenario.vehicle, scenario.env, scenario.y0, **scenario.options())


def _assert_same(a, b, rtol=0.0):
    la, ta = jax.tree.flatten(a)
    lb, tb = jax.tree.flatten(b)
    assert ta == tb
    for x, y in zip(la, lb):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=0)


def _key(scenario):
    args = (scenario.vehicle, scenario.env, scenario.y0)
    return programs.program_key("simulate", args, scenario.options())


def test_a_stored_program_flies_the_traced_flight_exactly(nesc):
    assert programs.store_dir() is not None  # conftest's cache
    # A program of its own (no other test flies this step limit): the test workers share the
    # session's caches, and a program that another worker put in JAX's cache first is loaded
    # from it, whose executable is not written (`test_a_damaged_executable_...`).
    own = dataclasses.replace(nesc, max_steps=nesc.max_steps + 7)
    stored = own.simulate()
    _assert_same(stored, _traced(own))
    key = _key(own)
    assert (programs.store_dir() / f"{key}.jaxexport").is_file()
    assert (programs.store_dir() / f"{key}.out").is_file()
    assert len(list(programs.store_dir().glob(f"{key}.*.xla"))) == 1  # its executable
    assert type(stored) is type(_traced(own))


def test_stored_channels_are_the_traced_ones(nesc):
    from launchjax.trajectory import _channels_jit

    traj = nesc.simulate()
    _assert_same(traj.channels(), _channels_jit(traj))
    args = (traj,)
    assert (programs.store_dir() / f"{programs.program_key('channels', args, {})}.out").is_file()


def test_options_are_checked_when_the_program_is_not_traced(nesc):
    """A program from the store (or reused for a second call of the same structure) is not
    traced, so `simulate`'s checks inside it do not run: they run before it. Output times of
    the stored program's shape but decreasing flew, with infinite states and status ok."""
    nesc.simulate()  # the program stored and loaded
    ts = np.asarray(nesc.ts)
    with pytest.raises(ValueError, match="ts must be non-decreasing"):
        nesc.simulate(ts=ts[::-1].copy())
    with pytest.raises(ValueError, match="ts must be non-decreasing"):
        nesc.simulate(ts=ts + 1.0)  # past t1
    with pytest.raises(ValueError, match="ts must be finite"):
        nesc.simulate(ts=np.where(ts == ts[3], np.nan, ts))
    y0 = nesc.y0
    bad = eqx.tree_at(lambda y: y.m, y0, np.asarray(np.nan))
    with pytest.raises(ValueError, match="y0.m"):
        nesc.simulate(bad)
    with pytest.raises(ValueError, match="y0.m must be > 0"):
        nesc.simulate(eqx.tree_at(lambda y: y.m, y0, np.asarray(-1.0)))
    with pytest.raises(ValueError, match=r"max_steps must be an int in \[1, 100000000\]"):
        nesc.simulate(max_steps=2**62)  # before: an OverflowError from diffrax's loop


def test_keys_see_every_static_value_and_the_arrays_shapes(nesc):
    again = launchjax.load_scenario(builtin_scenarios()["nesc_06"])
    assert _key(again) == _key(nesc)
    other_events = dataclasses.replace(nesc, events=())
    other_steps = dataclasses.replace(nesc, max_steps=nesc.max_steps + 1)
    other_ts = dataclasses.replace(nesc, ts=np.linspace(nesc.t0, nesc.t1, 7))
    keys = {_key(s) for s in (nesc, other_events, other_steps, other_ts)}
    assert len(keys) == 4
    # A different value of an array input is the same program.
    heavier = dataclasses.replace(nesc, y0=eqx.tree_at(lambda y: y.m, nesc.y0, nesc.y0.m * 2))
    assert _key(heavier) == _key(nesc)


def test_every_built_in_scenario_is_stored():
    for name, path in builtin_scenarios().items():
        assert _key(launchjax.load_scenario(path)) is not None, name


class _OwnDrag(launchjax.ConstantDrag):
    """A model class of the user's (defined outside launchjax)."""


def test_models_of_your_own_are_traced_not_stored(nesc):
    aero = nesc.vehicle.aero
    own = _OwnDrag(cd=aero.cd, area=aero.area)
    vehicle = eqx.tree_at(lambda v: v.aero, nesc.vehicle, own)
    user = dataclasses.replace(nesc, vehicle=vehicle)
    assert _key(user) is None
    _assert_same(user.simulate().ys, _traced(nesc).ys)  # flown all the same (by tracing)
    leaves, treedef = jax.tree.flatten(((vehicle, nesc.env, nesc.y0), user.options()))
    signature = programs._signature("simulate", treedef, leaves)
    assert programs._LOADED[signature] is None  # decided once for this process


def test_traced_arguments_take_the_caller_s_trace(nesc):
    fly = jax.jit(lambda y0: nesc.simulate(y0))  # the models are constants of this program:
    # XLA folds them: round-off, grown over the 300 output rows' integration (1.3e-14 at most,
    # measured on the 2-core VM, 2026-12-24)
    _assert_same(fly(nesc.y0).ys, _traced(nesc).ys, rtol=1e-13)


def test_a_damaged_program_is_traced_again_and_replaced(nesc, monkeypatch):
    nesc.simulate()
    path = programs.store_dir() / f"{_key(nesc)}.jaxexport"
    path.write_bytes(b"not a program")
    for executable in programs.store_dir().glob(f"{_key(nesc)}.*.xla"):
        executable.unlink()  # else the executable is run and the program never read
    monkeypatch.setattr(programs, "_LOADED", {})
    _assert_same(nesc.simulate(), _traced(nesc))
    # The file now holds a program again: it is read, not exported.
    monkeypatch.setattr(programs, "_LOADED", {})
    monkeypatch.setattr(programs, "_export", None)  # exporting would fail, and warn
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _assert_same(nesc.simulate(), _traced(nesc))


def test_a_damaged_executable_is_removed_and_the_program_compiled(nesc, monkeypatch):
    nesc.simulate()
    path = programs._executable_path(programs.store_dir() / _key(nesc))
    path.write_bytes(b"not an executable")  # (an earlier test may have removed the real one)
    monkeypatch.setattr(programs, "_LOADED", {})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _assert_same(nesc.simulate(), _traced(nesc))
    # Compiled from the stored program, which JAX's persistent cache held: an executable
    # loaded from that cache does not serialise whole, so none is written in its place.
    assert not path.exists()


def test_executables_are_kept_apart_by_xla_flags(monkeypatch):
    before = programs._executable_digest()
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", "") + " --xla_dump_to=/dev/null")
    assert programs._executable_digest() != before
    monkeypatch.setenv("LAUNCHJAX_CPU_THREADS", "7")
    assert programs._executable_digest() != before


_CHILD = """
import json, sys, warnings
import jax
import launchjax
from launchjax import programs
from launchjax.cli import builtin_scenarios
if sys.argv[1] == "load":
    programs._export = None  # a second export would fail (and warn): the program is read
    jax.export.deserialize = None  # and so would reading it: its executable is loaded
warnings.simplefilter("error")
traj = launchjax.load_scenario(builtin_scenarios()["nesc_06"]).simulate()
files = sorted(p.name for p in programs.store_dir().iterdir())
solver_modules = sorted({"diffrax", "optimistix", "lineax"} & set(sys.modules))
print(json.dumps({"r": traj.ys.r_i[-1].tolist(), "t": float(traj.ts[-1]), "files": files,
                  "solver_modules": solver_modules}))
"""


def test_a_second_process_flies_the_stored_program(tmp_path):
    env = os.environ | {"LAUNCHJAX_CACHE_DIR": str(tmp_path)}

    def run(mode):
        proc = subprocess.run(
            [sys.executable, "-c", _CHILD, mode], env=env, capture_output=True, text=True
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        return json.loads(proc.stdout.strip().splitlines()[-1])

    first, second = run("store"), run("load")
    assert first["files"] == second["files"]
    assert [name.split(".")[-1] for name in first["files"]] == ["xla", "jaxexport", "out"]
    assert second["r"] == first["r"] and second["t"] == first["t"]
    # Tracing needs diffrax; flying the stored program does not import it (`launchjax._solve`).
    assert first["solver_modules"] == ["diffrax", "lineax", "optimistix"]
    assert second["solver_modules"] == []


def test_importing_launchjax_does_not_import_diffrax():
    code = (
        "import sys, launchjax; "
        "print(sorted({'diffrax', 'optimistix', 'lineax'} & set(sys.modules)))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "[]"
    assert sorted(launchjax.SOLVERS) == sorted(
        ["tsit5", "dopri5", "dopri8", "bosh3", "heun", "euler"]
    )
    assert launchjax.SOLVERS["dopri8"].__name__ == "Dopri8"
