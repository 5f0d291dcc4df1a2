"""Lowered programs kept on disk: a second process runs a flight without tracing it again.

JAX's persistent compilation cache (`launchjax.cache`) keeps the XLA executable, but a process
can look it up only with the lowered program in hand, and tracing and lowering launchjax's
flight (Python: diffrax's solve, the vehicle's models, the events) is the larger part of a
warm start: 3.6 of 7.1 s for the Falcon 9 ascent on the 2-core VM of 2026-12-14, against 0.4 s
to rebuild the call from a stored program. So, while the compilation cache is on,
`Scenario.simulate` (and the `launchjax run` command) keep each flight's lowered program
(`jax.export`, serialised StableHLO) in ``programs/`` inside the cache directory, and
`MonteCarlo.compiled` each chunk's (`prepared`: a program that closes over a campaign's
settings, named also by their digest), named by a digest of everything that the program
depends on:

- the structure of the arguments with every value that is not an array (the numbers and
  names in the models' static fields and Python scalars, which tracing bakes into the
  program), and the shape and dtype of each array (arrays are the program's inputs);
- the source of launchjax itself (every ``.py`` and ``.npz`` file of the package);
- the versions of Python, JAX, jaxlib, diffrax, equinox, lineax, optimistix, NumPy and SciPy,
  the JAX settings that change tracing (x64, dtype and rank promotion, default matmul
  precision), ``EQX_ON_ERROR``, and the platform.

A program is stored only when the arguments hold launchjax's own models (or those versioned
packages' classes) and plain values: a model class of your own could change without the
digest seeing it (its file is not part of it), so such a flight is traced in every process as
before. The same goes for arguments that are traced (under `jax.jit`, `vmap`, `grad`: the
caller's program is being traced anyway) and static values whose text does not identify them
(an object printed with its address). Any failure to export, read or write a program falls
back to tracing. Deleting ``programs/`` (or the cache directory) empties the store.

A stored program is the traced one: the same StableHLO, compiled by XLA to the same
executable, so the flight is bitwise the same (tested).

The first process that compiles a stored program afresh also keeps its executable
(``KEY.DIGEST.xla``: `jax.experimental.serialize_executable`, zlib-compressed; DIGEST names
``XLA_FLAGS``, ``LAUNCHJAX_CPU_THREADS``, every JAX setting and the backend's version). A later
process loads and runs it without reading the program: no deserialising, lowering, or hashing of
the lowered module for JAX's cache key. Falcon 9's warm-cache start on the 2-core VM,
2026-12-18, in `benchmarks.single_flight` runs before and after (not interleaved): 1.9-2.1 ->
1.7-1.8 s, and NESC 06's 1.4-1.5 -> 1.2-1.3 s. An executable that JAX loaded from its persistent
cache is never written: it serialises without its compiled kernels, and one loaded from that
fails when it runs (jaxlib 0.10.2). So a cache that held a program before its executable was
kept goes on through JAX's cache. An executable file that does not load is removed.

Each stored program is two files: the serialised program and, in a pickle, the structure of its
output (and, once compiled afresh, its executable). Loading a pickle runs code, as loading
JAX's executables does: keep the cache directory private (it is created with mode 0700,
see `launchjax.cache`).
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pathlib
import pickle
import re
import sys
import warnings
import zlib
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import numpy as np

from launchjax.cache import error_checks_cached

__all__ = ["call", "prepared", "store_dir", "program_key", "tree_digest", "executable_file"]

_SUBDIR = "programs"
_PLAIN = (str, int, float, bool, complex, type(None))
"""Types of static leaves whose repr identifies their value exactly."""
_ADDRESS = re.compile(r" at 0x[0-9a-fA-F]+")
_PACKAGES = ("jax", "jaxlib", "diffrax", "equinox", "lineax", "optimistix", "numpy", "scipy")
_KNOWN_MODULES = ("builtins", "launchjax.") + tuple(f"{p}." for p in _PACKAGES)
"""Modules whose classes may be nodes of a stored program's arguments: launchjax's (its source
is in the digest) and the versioned dependencies' (e.g. equinox's sentinel for a missing
field, diffrax's adjoints)."""


def known_module(module: str) -> bool:
    """Whether a class of `module` may be part of a stored program's description:
    launchjax's (its source is in the digest), the versioned dependencies' and builtins."""
    return module.startswith(_KNOWN_MODULES) or module in ("launchjax", *_PACKAGES)


def store_dir() -> pathlib.Path | None:
    """Where lowered programs are kept: ``programs/`` in JAX's compilation cache directory
    (`launchjax.enable_compilation_cache`), or None while that cache is off or cannot hold
    launchjax's programs (``EQX_ON_ERROR=raise``: see `launchjax.cache`)."""
    directory = jax.config.jax_compilation_cache_dir
    if not directory or not error_checks_cached():  # host callbacks: neither is cached
        return None
    return pathlib.Path(directory) / _SUBDIR


@functools.cache
def _environment_digest() -> str:
    """launchjax's source files, the dependencies' versions and the tracing settings."""
    h = hashlib.sha256()
    package = pathlib.Path(__file__).resolve().parent
    for path in sorted(package.rglob("*")):
        if path.suffix in (".py", ".npz") and path.is_file():
            h.update(str(path.relative_to(package)).encode())
            h.update(path.read_bytes())
    for name in _PACKAGES:
        try:
            h.update(f"{name}={importlib.metadata.version(name)}".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{name}=?".encode())
    config = jax.config
    settings = (
        config.jax_enable_x64,
        config.jax_numpy_dtype_promotion,
        config.jax_numpy_rank_promotion,
        config.jax_default_matmul_precision,
        os.environ.get("EQX_ON_ERROR", "raise"),
        jax.default_backend(),
        sys.version_info[:2],
    )
    h.update(repr(settings).encode())
    return h.hexdigest()


def _own_types(treedef) -> bool:
    """Whether every node of `treedef` is a container or a class of `_KNOWN_MODULES`."""
    node = treedef.node_data()
    if node is not None:
        kind = node[0]
        module = getattr(kind, "__module__", "")
        if kind not in (tuple, list, dict) and not module.startswith(_KNOWN_MODULES):
            return False
    return all(_own_types(child) for child in treedef.children())


def program_key(name: str, args: tuple, kwargs: dict) -> str | None:
    """The digest naming the stored program of `name` called with (args, kwargs), or None
    when those arguments cannot be named safely (see the module docstring)."""
    leaves, treedef = jax.tree.flatten((args, kwargs))
    static = [leaf for leaf in leaves if not eqx.is_array(leaf)]
    if not all(type(leaf) in _PLAIN for leaf in static) or not _own_types(treedef):
        return None
    text = repr(treedef)
    if _ADDRESS.search(text):
        return None
    avals = [
        (leaf.shape, str(leaf.dtype), bool(getattr(leaf, "weak_type", False)))
        if eqx.is_array(leaf)
        else repr(leaf)
        for leaf in leaves
    ]
    h = hashlib.sha256(_environment_digest().encode())
    h.update(name.encode())
    h.update(text.encode())
    h.update(repr(avals).encode())
    return h.hexdigest()[:32]


def tree_digest(tree) -> str | None:
    """SHA-256 of a PyTree's structure, static fields and array values: what `program_key`
    names, with the arrays' values instead of their shapes (the Monte Carlo manifest's
    nominal model). None when the structure's repr holds an object's address."""
    leaves, treedef = jax.tree.flatten(tree)
    text = repr(treedef)
    if _ADDRESS.search(text):
        return None
    h = hashlib.sha256(text.encode())
    for leaf in leaves:
        if eqx.is_array(leaf) or isinstance(leaf, np.ndarray):
            a = np.asarray(leaf)
            h.update(repr((a.shape, str(a.dtype))).encode())
            h.update(np.ascontiguousarray(a).tobytes())
        else:
            h.update(repr(leaf).encode())
    return h.hexdigest()


class _Stored:
    """A program of fixed argument structure: its executable over the arrays of the
    arguments, the array outputs put back into the output's structure.

    The executable is the one read from the program's executable file (`_read_executable`),
    or else compiled from the stored program at the first call (through JAX's persistent
    cache, as a traced program would be) and written there (`_compile`).
    """

    def __init__(self, exported, executable, skeleton: Any, is_array: list[bool], path):
        self.exported, self.executable, self.path = exported, executable, path
        leaves, self.treedef = jax.tree.flatten(skeleton)  # arrays' places hold 0
        self.parts = list(zip(is_array, leaves))

    def ready(self, arrays) -> None:
        """The executable compiled for `arrays` (or loaded) now, if it is not yet."""
        if self.executable is None:
            self.executable = _compile(self.exported, self.path, arrays)

    def __call__(self, arrays):
        self.ready(arrays)
        out = iter(self.executable(*arrays))
        leaves = [next(out) if is_array else value for is_array, value in self.parts]
        return jax.tree.unflatten(self.treedef, leaves)


def _executable_digest() -> str:
    """What an executable depends on beyond its program: XLA's flags as this process
    created its client (launchjax's own are in the cache directory's name), the CPU pool
    size, every JAX setting, and the backend's version."""
    from launchjax import xla_flags

    h = hashlib.sha256()
    h.update(repr(os.environ.get("XLA_FLAGS", "")).encode())
    h.update(repr(xla_flags.added()).encode())
    h.update(repr(os.environ.get("LAUNCHJAX_CPU_THREADS", "")).encode())
    h.update(repr(sorted(jax.config.values.items(), key=lambda kv: kv[0])).encode())
    client = jax.devices()[0].client
    h.update(f"{client.platform} {client.platform_version}".encode())
    return h.hexdigest()[:16]


def _executable_path(path: pathlib.Path) -> pathlib.Path:
    return path.with_suffix(f".{_executable_digest()}.xla")


def executable_file(key: str) -> pathlib.Path | None:
    """The file that holds (or would hold) the executable of the program `key`
    (`program_key`) for this process's settings; None while the store is off."""
    directory = store_dir()
    return None if directory is None else _executable_path(directory / key)


def _read_executable(path: pathlib.Path) -> Callable | None:
    from jax.experimental import serialize_executable

    if not path.is_file():
        return None
    try:
        blob, in_tree, out_tree = pickle.loads(zlib.decompress(path.read_bytes()))
        return serialize_executable.deserialize_and_load(blob, in_tree, out_tree)
    except Exception:  # noqa: BLE001 - damaged: removed (`_compile` may write it again)
        path.unlink(missing_ok=True)
        return None


_HITS = {"count": 0, "listening": False}


def _count_hit(event: str, **kwargs) -> None:
    if event.endswith("/compilation_cache/cache_hits"):
        _HITS["count"] += 1


def _cache_hits() -> int:
    """How many executables this process has loaded from JAX's persistent cache since this
    was first called (`jax.monitoring` events)."""
    if not _HITS["listening"]:
        jax.monitoring.register_event_listener(_count_hit)
        _HITS["listening"] = True
    return _HITS["count"]


def _compile(exported, path: pathlib.Path, arrays: list) -> Callable:
    """The stored program `exported` compiled for `arrays`, its executable written next to
    the program (`_executable_path`) for the next process.

    A warm start that reads it skips deserialising the program, lowering its call and
    computing JAX's cache key for it (serialising the lowered module and hashing it). The
    file is the serialised executable (`jax.experimental.serialize_executable`),
    zlib-compressed (~5 x smaller; 3 ms to decompress NESC 06's 1.3 MB).
    """
    from jax.experimental import serialize_executable

    hits = _cache_hits()
    compiled = jax.jit(exported.call).lower(*arrays).compile()
    if _cache_hits() != hits:
        # Loaded from JAX's persistent cache: such an executable serialises without its
        # compiled kernels, and one loaded from that fails when run ("NOT_FOUND: Function
        # ... not found", jaxlib 0.10.2). Only a freshly compiled one is written.
        return compiled
    where = _executable_path(path)
    try:
        _replace(where, zlib.compress(pickle.dumps(serialize_executable.serialize(compiled)), 1))
    except Exception as err:  # noqa: BLE001 - not serialisable, or not writable: run it anyway
        warnings.warn(f"launchjax: executable not stored ({where}: {err})", stacklevel=4)
    return compiled


_LOADED: dict[tuple, _Stored | None] = {}
"""The programs loaded in this process, by `_signature` (None: this signature is traced)."""


def _export(fn: Callable, args: tuple, kwargs: dict) -> tuple[bytes, tuple]:
    """fn over (args, kwargs) exported with the arrays as inputs: the serialised program and
    its output's description (a skeleton with 0 in the arrays' places, and which leaves are
    arrays)."""
    dynamic, static = eqx.partition((args, kwargs), eqx.is_array)
    arrays, treedef = jax.tree.flatten(dynamic)
    described = []

    def flat(*arrays):
        a, k = eqx.combine(jax.tree.unflatten(treedef, arrays), static)
        leaves, out_treedef = jax.tree.flatten(fn(*a, **k))
        is_array = [eqx.is_array(leaf) for leaf in leaves]
        skeleton = [0 if arr else leaf for arr, leaf in zip(is_array, leaves)]
        described.append((jax.tree.unflatten(out_treedef, skeleton), is_array))
        return [leaf for arr, leaf in zip(is_array, leaves) if arr]

    exported = jax.export.export(jax.jit(flat))(*arrays)
    return exported.serialize(), described[0]


def _replace(where: pathlib.Path, data: bytes) -> None:
    """`where` holds `data`, written whole or not at all (a temporary file, then renamed):
    another process never reads half a file."""
    tmp = where.with_name(f"{where.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, where)


def _write(path: pathlib.Path, blob: bytes, out: tuple) -> None:
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    for suffix, data in ((".out", pickle.dumps(out)), (".jaxexport", blob)):
        _replace(path.with_suffix(suffix), data)  # the program last: it marks a complete pair


def _read(path: pathlib.Path) -> tuple[bytes, tuple] | None:
    try:
        blob = path.with_suffix(".jaxexport").read_bytes()
        out = pickle.loads(path.with_suffix(".out").read_bytes())
    except Exception:  # noqa: BLE001 - missing or damaged (a pickle can fail in many ways)
        return None
    return blob, out


def _program(blob: bytes, out: tuple, path: pathlib.Path) -> _Stored | None:
    """The program stored at `path` (`blob`, its output's description `out`): its executable
    when one is stored and loads, else the deserialised program; None when damaged."""
    try:
        skeleton, is_array = out
        executable = _read_executable(_executable_path(path))
        exported = None if executable is not None else jax.export.deserialize(bytearray(blob))
        return _Stored(exported, executable, skeleton, is_array, path)
    except Exception:  # noqa: BLE001 - a damaged file
        return None


def _load(name: str, fn: Callable, args: tuple, kwargs: dict, path: pathlib.Path) -> _Stored | None:
    """The program stored at `path`; else `fn` exported and stored there (a damaged one
    replaced); None when that fails too (the caller traces)."""
    found = _read(path)
    program = None if found is None else _program(*found, path)
    if program is not None:
        return program
    try:
        blob, out = _export(fn, args, kwargs)
    except Exception as err:  # noqa: BLE001 - any failure: trace as before
        warnings.warn(f"launchjax: {name} not stored ({type(err).__name__}: {err})", stacklevel=3)
        return None
    try:
        _write(path, blob, out)
    except OSError as err:
        warnings.warn(f"launchjax: {name} not stored ({path}: {err})", stacklevel=3)
    return _program(blob, out, path)


def call(name: str, fn: Callable, jitted: Callable, *args, **kwargs):
    """``fn(*args, **kwargs)``, from the stored program when there is one.

    Args:
        name: the program's name in its key (one per `fn`).
        fn: the function; its non-array arguments are static (as under `eqx.filter_jit`).
        jitted: ``eqx.filter_jit(fn)``, used when the program is not stored (cache off,
            traced arguments, models of your own: see the module docstring).
    """
    leaves, treedef = jax.tree.flatten((args, kwargs))
    directory = store_dir()
    if directory is None or any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
        return jitted(*args, **kwargs)
    signature = _signature(name, treedef, leaves)
    if signature is None or signature not in _LOADED:
        key = program_key(name, args, kwargs)
        program = None if key is None else _load(name, fn, args, kwargs, directory / key)
        if signature is not None:
            _LOADED[signature] = program  # None: not storable, traced (tried once)
    else:
        program = _LOADED[signature]
    if program is None:
        return jitted(*args, **kwargs)
    return program([leaf for leaf in leaves if eqx.is_array(leaf)])


def prepared(name: str, fn: Callable, args: tuple, salt: str) -> Callable | None:
    """``fn``'s program for arguments like `args`, from the store (else exported and stored
    now), compiled and ready: a function of arguments of `args`' structure (their arrays may
    differ); None while the store is off or `args` cannot be named (the caller compiles as
    before).

    For a program that closes over more than its arguments (a Monte Carlo campaign's chunk,
    whose dispersions and settings are Python objects): `salt` must be a digest of all of
    that, and it is part of the program's name. Compiling happens here, not at the first
    call (the caller times it).
    """
    directory = store_dir()
    if directory is None:
        return None
    key = program_key(f"{name}:{salt}", args, {})
    program = None if key is None else _load(name, fn, args, {}, directory / key)
    if program is None:
        return None

    def arrays_of(a):
        return [leaf for leaf in jax.tree.leaves((a, {})) if eqx.is_array(leaf)]

    program.ready(arrays_of(args))
    return lambda *a: program(arrays_of(a))


def _signature(name: str, treedef, leaves: list):
    """A hashable stand-in for `program_key` within one process (the tree structure, the
    static values and the arrays' shapes and dtypes of the flattened arguments), or None when
    it is not hashable."""
    parts = tuple(
        (leaf.shape, leaf.dtype, getattr(leaf, "weak_type", False))
        if eqx.is_array(leaf)
        else (type(leaf), leaf)
        for leaf in leaves
    )
    signature = (name, treedef, parts)
    try:
        hash(signature)
    except TypeError:
        return None
    return signature
