"""The number of threads XLA's CPU client runs a compiled program on.

launchjax's programs are loops of many small operations (a solver step is a few hundred
fused kernels of a few state vectors each, or of one chunk of a Monte Carlo batch). XLA's CPU
runtime runs independent kernels of a program concurrently on a thread pool with one thread
per core, and for kernels this small the hand-offs between threads cost more than the work
they share. Measured on the 2-core machine of `benchmarks/results` (a 256-sample chunk of the
built-in Falcon 9 campaign, 201 output times): 27 ms per flight with the pool of 2 threads,
12 ms with 1; two processes of one thread each, one per core, 13 ms each at once.

The pool is created once per process, with the JAX CPU client, and its size is the number of
cores the process may run on (`os.sched_getaffinity`) then; JAX has no option for it. So
`configure` narrows the process to `threads` cores while the client is created and widens it
(every thread of the process) back afterwards: the program then runs on `threads` threads and
the operating system may still place them on any core, which leaves the other cores to other
processes (the workers of a `MonteCarlo.run`, pytest-xdist workers).

`import launchjax` calls `configure()`: the pool has ``LAUNCHJAX_CPU_THREADS`` threads,
default 1; ``LAUNCHJAX_CPU_THREADS=0`` keeps JAX's own choice (one per core; for a process
that also runs large array programs of its own). It changes nothing when JAX's backends were
created before launchjax was imported (JAX's choice is kept) or where the operating system has
no `sched_setaffinity` (macOS, Windows).
"""

from __future__ import annotations

import os

__all__ = ["configure", "backends_exist", "ENV_VAR"]

ENV_VAR = "LAUNCHJAX_CPU_THREADS"
DEFAULT_THREADS = 1


def backends_exist() -> bool:
    """Whether JAX has made its backends (the CPU client among them) in this process."""
    from jax._src import xla_bridge  # the public API cannot tell whether the client exists

    return xla_bridge.backends_are_initialized()


def _requested(threads) -> int:
    if threads is None:
        raw = os.environ.get(ENV_VAR, str(DEFAULT_THREADS))
        where = f"{ENV_VAR}={raw!r}"
        try:
            threads = int(raw)
        except ValueError:
            raise ValueError(f"{where}: must be an integer >= 0 (0: JAX's default)") from None
    else:
        where = f"threads={threads!r}"
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise ValueError(f"{where}: must be an integer >= 0 (0: JAX's default)")
    return threads


def _set_all_threads(cpus) -> None:
    """The CPU affinity of every thread of this process (Linux: /proc/self/task)."""
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    for tid in tids:
        try:
            os.sched_setaffinity(tid, cpus)
        except OSError:  # a thread that ended meanwhile
            pass


def configure(threads: int | None = None) -> int | None:
    """Create JAX's CPU client with a pool of `threads` threads (None: ``LAUNCHJAX_CPU_THREADS``,
    default 1; 0: JAX's default, one per core).

    Returns the pool size set, or None when nothing was changed: `threads` is 0 or not fewer
    than the cores available, JAX's backends already exist, or the platform has no
    `os.sched_setaffinity`. Raises ValueError for a negative or non-integer count.
    """
    threads = _requested(threads)
    if threads == 0 or not hasattr(os, "sched_setaffinity"):
        return None
    if backends_exist():
        return None
    cpus = os.sched_getaffinity(0)
    if threads >= len(cpus):
        return None
    import jax

    os.sched_setaffinity(0, set(sorted(cpus)[:threads]))
    try:
        jax.devices("cpu")  # creates the CPU client: its pool is sized from the affinity now
    finally:
        _set_all_threads(cpus)
    return threads
