"""XLA flags for launchjax's CPU programs, in force when `import launchjax` makes JAX's CPU client.

launchjax's programs are loops (a solver's steps, a Runge-Kutta step's stages) whose bodies
are a few hundred small kernels on a few state vectors each. Three of XLA's CPU compiler
choices are wrong for them, and `import launchjax` changes all three:

- **Loops compiled as one function** (``--xla_backend_extra_options=
  xla_cpu_small_while_loop_byte_threshold=2**40``). XLA's CPU runtime runs a loop body as a
  graph of separate kernels ("thunks"), each a call through its executor, which hands
  independent kernels between threads unless every buffer of the body is at most 512 bytes
  (about 40 % of a flight's time went there, measured with a jaxlib patched to run them in
  order). XLA's `SmallWhileLoopHoistingPass` instead compiles a whole while loop, body and
  all nested loops, into one function (the "small call" of its classic code generator), but
  only when one iteration accesses fewer bytes than this threshold, 1024 by default, which
  launchjax's loops exceed (the atmosphere table alone is 7 kB). launchjax raises the
  threshold to 2**40 bytes, so that every loop is one function (XLA never hoists a loop that
  holds a custom call, scatter or sort). Measured on the 2-core machine of
  `benchmarks/results` (jaxlib 0.10.2, 2026-12-14, A/B in fresh processes):

      Falcon 9 crosswind tuning loss (one 200 s flight)   24.7 ms -> 4.0 ms, compile 7.0 s both
      its 10-parameter reverse-mode gradient              166 ms -> 20-29 ms (two runs)
      Falcon 9 Monte Carlo chunk of 256                   118 -> 128 flights/s
      NESC 06 Monte Carlo chunk of 64                     2574 -> 5113 flights/s

  Results agree to round-off (the tuning loss to 7e-11 relative). One exception was found,
  at LLVM's optimisation level 0 only (``--xla_backend_optimization_level=0``, which the test
  suite uses to compile faster, never the default): a `lax.cond` variant of
  `LaunchVehicle.phase_end` gave a reverse-mode gradient 1.1e-4 off (relative) with this flag,
  right without it and at levels 1 and 2 (jaxlib 0.10.2, 2026-12-18). The lift-off condition
  on `LaunchVehicle.flight_constants` later gave that gradient 1e-4 off at level 0 without
  this flag too, so level 0 is the cause there; right at levels 1, 2 and the default (the
  suite checks that gradient at XLA's default level).

- **No YNNPACK kernels for small matrix products** (``--xla_cpu_experimental_ynn_fusion_type=``,
  an empty list). XLA's CPU compiler hands matrix products to the YNNPACK library as "custom
  fusions", and a loop holding one is never compiled as one function (above). A 3 x 3 rotation
  applied to the 10 tangents of a forward-mode gradient is such a product, so its loops stayed
  kernel graphs: the Falcon 9 10-parameter forward-mode gradient took 140 ms; without YNNPACK
  fusions, 37 ms (jaxlib 0.10.2, 2026-12-14). launchjax's products are all 3 x 3 or so, far
  below the sizes where a library call pays.

- **The older kernel generator** (``--xla_cpu_use_fusion_emitters=false``). XLA's CPU compiler
  has two code generators for fused element-wise kernels: the MLIR "fusion emitters" (XLA's
  default since 2025) and the older elemental IR emitter. For launchjax's thousands of small
  fusions the older one compiles faster, runs no slower and needs less memory (jaxlib
  0.10.2, 2026-12-13, before the loop change above):

      the Falcon 9 flight, cold compile          12.1-13.5 s -> 8.6-10.7 s
      its warm flight (median of 30)             55-73 ms    -> 41-67 ms
      NESC 06 reverse-mode gradient, XLA only    9.5 s       -> 7.2 s  (backend optimisation off)
      Falcon 9 Monte Carlo chunk of 256          50 flights/s, 1.76 GB -> 60 flights/s, 1.19 GB

`import launchjax` creates JAX's CPU client inside `applied()`, which appends `FLAGS` to
``XLA_FLAGS`` while the client is created and puts the variable back as it was afterwards
(XLA reads it once, when it creates the client), so that subprocesses, which may run another
jaxlib, never inherit a flag they did not ask for (launchjax's own subprocesses, the Monte
Carlo workers and notebook kernels, import launchjax and set it themselves). A flag is set only

- while JAX's backends do not exist yet (afterwards a change would not apply, and nothing is
  changed);
- when ``XLA_FLAGS`` does not name it already:
  ``XLA_FLAGS=--xla_cpu_use_fusion_emitters=true`` keeps XLA's default emitters,
  ``--xla_cpu_experimental_ynn_fusion_type=dot`` YNNPACK's products, and
  ``--xla_backend_extra_options=...`` of your own replaces launchjax's (add
  ``xla_cpu_small_while_loop_byte_threshold=1099511627776`` to it to keep the loops whole);
- for the jaxlib versions in `TESTED_JAXLIB`: XLA aborts the process on a flag it does not
  know, and XLA is retiring the older emitter, so no flag is set for a jaxlib they were not
  tried with. With another jaxlib, nothing changes (set the flags yourself if that XLA
  knows them).

The flags added in this process are `added()`. JAX's persistent compilation cache keys on
``XLA_FLAGS`` as it is when a program compiles, which no longer names them, so
`launchjax.enable_compilation_cache` keeps the executables of processes with and without them
apart (a subdirectory per set of flags, `cache_tag`): a program compiled without the loop
change runs several times slower, and must not be loaded by a process that has it.
"""

from __future__ import annotations

import contextlib
import hashlib
import os

__all__ = ["added", "applied", "cache_tag", "flags_to_add", "FLAGS", "TESTED_JAXLIB"]

SMALL_LOOP_BYTES = 2**40
"""`xla_cpu_small_while_loop_byte_threshold`: loops accessing fewer bytes per iteration are
compiled as one function (XLA's default 1024; this one takes every loop)."""

FLAGS = {
    "xla_cpu_use_fusion_emitters": "false",
    "xla_backend_extra_options": f"xla_cpu_small_while_loop_byte_threshold={SMALL_LOOP_BYTES}",
    "xla_cpu_experimental_ynn_fusion_type": "",
}
"""Flag -> value set on import (see the module docstring)."""

_added: tuple[str, ...] = ()
"""The flags `applied` added when it made this process's client."""

TESTED_JAXLIB = ((0, 10),)
"""(major, minor) versions of jaxlib for which `FLAGS` were measured and are set."""


def _jaxlib_version() -> tuple[int, ...]:
    import jaxlib  # imported with jax already

    parts = []
    for piece in jaxlib.__version__.split(".")[:2]:
        digits = "".join(c for c in piece if c.isdigit())
        parts.append(int(digits) if digits else 0)
    return tuple(parts)


def flags_to_add(environ=None) -> list[str]:
    """The flags (``--name=value``) `applied` would add to ``XLA_FLAGS`` in `environ`
    (default `os.environ`) now; none when the module docstring's conditions say no."""
    environ = os.environ if environ is None else environ
    if _jaxlib_version() not in TESTED_JAXLIB:
        return []
    from launchjax.threads import backends_exist

    if backends_exist():
        return []
    current = environ.get("XLA_FLAGS", "")
    return [f"--{name}={value}" for name, value in FLAGS.items() if name not in current]


@contextlib.contextmanager
def applied(environ=None):
    """Within the block, ``XLA_FLAGS`` has `flags_to_add` appended; on leaving it, JAX's CPU
    client exists (made here if the block did not make it) and ``XLA_FLAGS`` is as before.

    Yields the flags added (none: nothing is changed, and no client is made here)."""
    environ = os.environ if environ is None else environ
    added = flags_to_add(environ)
    if not added:
        yield []
        return
    previous = environ.get("XLA_FLAGS")
    environ["XLA_FLAGS"] = " ".join([(previous or "").strip(), *added]).strip()
    try:
        yield added
        import jax

        jax.devices("cpu")  # XLA reads XLA_FLAGS now, once per process
        global _added
        _added = tuple(added)
    finally:
        if previous is None:
            environ.pop("XLA_FLAGS", None)
        else:
            environ["XLA_FLAGS"] = previous


def added() -> tuple[str, ...]:
    """The flags (``--name=value``) launchjax added when it made this process's CPU client;
    empty when it added none (see the module docstring's conditions)."""
    return _added


def cache_tag() -> str:
    """A directory name for the compiled programs of this process's flags: ``xla-`` and a
    hash of `added()`, or ``""`` when launchjax added none (then ``XLA_FLAGS`` as it is when a
    program compiles, part of JAX's own cache key, is all there is)."""
    if not _added:
        return ""
    return "xla-" + hashlib.sha256(" ".join(sorted(_added)).encode()).hexdigest()[:12]
