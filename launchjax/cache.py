"""JAX's persistent compilation cache for launchjax's programs: a second process starts warm.

XLA compilation dominates the first flight of a process (seconds), and a process forgets it
when it exits. JAX can store compiled executables on disk, keyed by the lowered program, the
compile options, the device and the JAX/jaxlib versions, so that a later process lowering the
same program loads the executable instead of compiling it. JAX saves only the XLA
compilation: tracing and lowering (Python) are paid again in every process, except for the
flights of `Scenario.simulate` (and `launchjax run`), whose lowered programs launchjax keeps
beside the executables (`launchjax.programs`).

    import launchjax
    launchjax.enable_compilation_cache()      # ~/.cache/launchjax/jax, or $LAUNCHJAX_CACHE_DIR

The `launchjax` command calls it. ``LAUNCHJAX_CACHE_DIR=DIR`` moves the cache and switches it
on in every process that imports launchjax, ``LAUNCHJAX_CACHE_DIR=off`` switches it off;
deleting the directory empties it (entries of other JAX versions are never read again; JAX
does not evict them unless ``jax_compilation_cache_max_size`` is set, which needs the
`filelock` package). JAX trusts its cache: whoever can write to the directory can run code in
the processes that read it, so keep it private (it is created with mode 0700).

Two things kept launchjax's programs out of the cache:

- JAX never writes an executable that calls back into Python (host callbacks). Under
  equinox's default ``EQX_ON_ERROR=raise``, every runtime check (`eqx.error_if`) is a host
  callback, and diffrax adds two to every solve whose save times are traced (``saveat.ts must
  be increasing`` and ``must lie between t0 and t1``): every launchjax program has them, since
  each segment of `simulate` saves at the output times clipped to its own span. Under
  ``EQX_ON_ERROR=nan`` a check is a select that returns NaN instead of raising: no callback,
  and the program is cached. Importing launchjax therefore sets ``EQX_ON_ERROR=nan``
  (`default_error_mode`) unless the variable is already set or equinox was imported first.
  Nothing is lost in launchjax's programs: those two checks cannot fail there (the output
  times are checked on the host when concrete, and the clip keeps them ordered inside the
  segment); failures are data anyway (``throw=False``, a status per flight, NaN flagged
  ``nonfinite``). What changes: an `eqx.error_if` of your own code in the same process returns
  NaN instead of raising, and output times that are traced *and* decreasing give NaN states
  instead of an error. ``EQX_ON_ERROR=raise`` (set before importing) restores equinox's
  default, at the price of a cold compilation in every process.
- JAX stores only programs that took at least ``jax_persistent_cache_min_compile_time_secs``
  (1 s) to compile; launchjax's small eager helpers (building the initial state, tables) take
  10-100 ms each, tens of them per run, so the threshold is set to 0 and they are cached too.
"""

from __future__ import annotations

import os
import pathlib
import sys
import warnings

__all__ = [
    "enable_compilation_cache",
    "enable_if_requested",
    "cache_dir",
    "default_error_mode",
    "error_checks_cached",
]

ENV_VAR = "LAUNCHJAX_CACHE_DIR"
"""Environment variable: the cache directory, or one of `OFF` to switch the cache off."""

OFF = ("off", "0", "false", "no", "none", "")
"""Values of LAUNCHJAX_CACHE_DIR (any case) that switch the cache off."""

_UNCACHEABLE_MODES = ("raise", "breakpoint")
"""EQX_ON_ERROR values under which equinox's runtime checks are host callbacks."""


def default_error_mode() -> None:
    """Set ``EQX_ON_ERROR=nan`` unless it is set or equinox is already imported (see module).

    equinox reads the variable once, when it is imported, so this must run first: launchjax's
    ``__init__`` calls it before importing anything else.
    """
    if "equinox" not in sys.modules:
        os.environ.setdefault("EQX_ON_ERROR", "nan")


def enable_if_requested() -> pathlib.Path | None:
    """`enable_compilation_cache` if $LAUNCHJAX_CACHE_DIR names a directory (importing
    launchjax calls it: setting the variable switches the cache on in every process, e.g.
    notebook kernels and scripts, not only in the `launchjax` command)."""
    value = os.environ.get(ENV_VAR)
    if value is None or value.strip().lower() in OFF:
        return None
    return enable_compilation_cache()


def error_checks_cached() -> bool:
    """Whether programs with equinox runtime checks can be cached in this process
    (``EQX_ON_ERROR`` is ``nan`` or ``off``, as equinox read it at import)."""
    return os.environ.get("EQX_ON_ERROR", "raise") not in _UNCACHEABLE_MODES


def cache_dir(path: str | os.PathLike | None = None) -> pathlib.Path | None:
    """The cache directory: `path`, else $LAUNCHJAX_CACHE_DIR, else the user cache
    (``$XDG_CACHE_HOME/launchjax/jax``, default ``~/.cache/launchjax/jax``); None when the
    chosen value is one of `OFF` (the cache is off)."""
    value = os.fspath(path) if path is not None else os.environ.get(ENV_VAR)
    if value is None:
        base = os.environ.get("XDG_CACHE_HOME") or pathlib.Path.home() / ".cache"
        return pathlib.Path(base) / "launchjax" / "jax"
    if value.strip().lower() in OFF:
        return None
    return pathlib.Path(value).expanduser()


def enable_compilation_cache(path: str | os.PathLike | None = None) -> pathlib.Path | None:
    """Store compiled programs in, and load them from, a persistent cache directory.

    Call it before the first compilation of the process that should be cached (earlier
    programs are compiled as usual). Sets ``jax_compilation_cache_dir`` and caches programs of
    any compile time (``jax_persistent_cache_min_compile_time_secs = 0``). Warns when
    equinox's runtime checks raise (``EQX_ON_ERROR=raise``): launchjax's flights would then
    not be cached.

    Args:
        path: the directory (created if missing); default: see `cache_dir`. A value in `OFF`
            (or LAUNCHJAX_CACHE_DIR=off with no path) leaves the cache off.

    Returns:
        The cache directory, or None when the cache is off: `path` (or `cache_dir`'s choice)
        and, in a process whose CPU client launchjax made with its XLA flags, a subdirectory
        named for them (`launchjax.xla_flags.cache_tag`; JAX's cache key does not see them).
    """
    import jax

    if path is None and ENV_VAR not in os.environ and jax.config.jax_compilation_cache_dir:
        return pathlib.Path(jax.config.jax_compilation_cache_dir)  # the user's own JAX setting
    directory = cache_dir(path)
    if directory is None:
        return None
    from launchjax.xla_flags import cache_tag

    tag = cache_tag()
    directory = directory / tag if tag else directory
    try:
        directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as err:
        warnings.warn(f"launchjax: compilation cache off ({directory}: {err})", stacklevel=2)
        return None
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    if not error_checks_cached():
        warnings.warn(
            f"EQX_ON_ERROR={os.environ.get('EQX_ON_ERROR', 'raise')}: equinox's runtime checks "
            "are host callbacks, which JAX never caches, so launchjax's flights will compile "
            "again in every process (set EQX_ON_ERROR=nan before importing equinox or "
            "launchjax to cache them)",
            stacklevel=2,
        )
    return directory
