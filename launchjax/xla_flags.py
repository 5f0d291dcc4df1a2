"""XLA flags for launchjax's CPU programs, set on import before JAX creates its CPU client.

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

`import launchjax` calls `configure()`, which appends ``--xla_cpu_use_fusion_emitters=false``
to ``XLA_FLAGS``, only

- while JAX's backends do not exist yet (XLA reads the variable once, when the first client
  is created; afterwards a change would not apply, and nothing is changed);
- when ``XLA_FLAGS`` does not name the flag already
  (``XLA_FLAGS=--xla_cpu_use_fusion_emitters=true`` keeps XLA's default);
- for the jaxlib versions in `TESTED_JAXLIB`: XLA aborts the process on a flag it does not
  know, and XLA is retiring the older emitter, so the flag is never set for a jaxlib it was
  not tried with. With another jaxlib, nothing changes (set the flag yourself if that XLA
  knows it).

The variable is inherited by subprocesses (Monte Carlo workers, notebook kernels), which get
the same programs. The persistent compilation cache keys on ``XLA_FLAGS``, so its entries are
never mixed with those of other flags.
"""

from __future__ import annotations

import os

__all__ = ["configure", "FLAGS", "TESTED_JAXLIB"]

FLAGS = {"xla_cpu_use_fusion_emitters": "false"}
"""Flag -> value set on import (see the module docstring)."""

TESTED_JAXLIB = ((0, 10),)
"""(major, minor) versions of jaxlib for which `FLAGS` were measured and are set."""


def _jaxlib_version() -> tuple[int, ...]:
    from importlib.metadata import PackageNotFoundError, version

    try:
        text = version("jaxlib")
    except PackageNotFoundError:
        return ()
    parts = []
    for piece in text.split(".")[:2]:
        digits = "".join(c for c in piece if c.isdigit())
        parts.append(int(digits) if digits else 0)
    return tuple(parts)


def configure(environ=None) -> list[str]:
    """Append `FLAGS` to ``XLA_FLAGS`` in `environ` (default `os.environ`) where the module
    docstring says so; the flags added (``--name=value``), none when nothing changed."""
    environ = os.environ if environ is None else environ
    if _jaxlib_version() not in TESTED_JAXLIB:
        return []
    from jax._src import xla_bridge  # the public API cannot tell whether a client exists

    if xla_bridge.backends_are_initialized():
        return []
    current = environ.get("XLA_FLAGS", "")
    added = [f"--{name}={value}" for name, value in FLAGS.items() if name not in current]
    if added:
        environ["XLA_FLAGS"] = " ".join([current.strip(), *added]).strip()
    return added
