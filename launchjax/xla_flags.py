"""XLA flags for launchjax's CPU programs, in force when `import launchjax` makes JAX's CPU client.

XLA's CPU compiler has two code generators for fused element-wise kernels: the MLIR "fusion
emitters" (XLA's default since 2025) and the older elemental IR emitter. launchjax's programs
are loops of several thousand small fusions (a solver step is a few hundred kernels of a few
state vectors each), and for them the older emitter compiles faster, runs no slower and needs
less memory. Measured on the 2-core machine of `benchmarks/results` (jaxlib 0.10.2,
2026-12-13, A/B runs of the same code in fresh processes):

    the Falcon 9 flight, cold compile          12.1-13.5 s -> 8.6-10.7 s
    its warm flight (median of 30)             55-73 ms    -> 41-67 ms
    NESC 06 reverse-mode gradient, XLA only    9.5 s       -> 7.2 s  (backend optimisation off)
    Falcon 9 Monte Carlo chunk of 256          50 flights/s, 1.76 GB -> 60 flights/s, 1.19 GB

`import launchjax` creates JAX's CPU client inside `applied()`, which appends
``--xla_cpu_use_fusion_emitters=false`` to ``XLA_FLAGS`` while the client is created and
puts the variable back as it was afterwards (XLA reads it once, when it creates the client),
so that subprocesses, which may run another jaxlib, never inherit a flag they did not ask for
(launchjax's own subprocesses, the Monte Carlo workers and notebook kernels, import launchjax
and set it themselves). The flag is set only

- while JAX's backends do not exist yet (afterwards a change would not apply, and nothing is
  changed);
- when ``XLA_FLAGS`` does not name the flag already
  (``XLA_FLAGS=--xla_cpu_use_fusion_emitters=true`` keeps XLA's default);
- for the jaxlib versions in `TESTED_JAXLIB`: XLA aborts the process on a flag it does not
  know, and XLA is retiring the older emitter, so the flag is never set for a jaxlib it was
  not tried with. With another jaxlib, nothing changes (set the flag yourself if that XLA
  knows it).

JAX's persistent compilation cache keys on ``XLA_FLAGS`` as it is when a program compiles, so
launchjax's entries are keyed as if the flag were not set: an executable of either code
generator may be loaded for the other, which computes the same results to round-off.
"""

from __future__ import annotations

import contextlib
import os

__all__ = ["applied", "flags_to_add", "FLAGS", "TESTED_JAXLIB"]

FLAGS = {"xla_cpu_use_fusion_emitters": "false"}
"""Flag -> value set on import (see the module docstring)."""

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
    finally:
        if previous is None:
            environ.pop("XLA_FLAGS", None)
        else:
            environ["XLA_FLAGS"] = previous
