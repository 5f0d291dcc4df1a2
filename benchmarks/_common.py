"""Shared helpers of the benchmark scripts: machine record, timing, JSON lines, child
processes. JAX is imported by the helpers that need it, so that a script's parent process can
start its measuring children without making a JAX client itself."""

from __future__ import annotations

import json
import os
import pathlib
import platform
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
CACHE_ENV = "LAUNCHJAX_CACHE_DIR"  # launchjax.cache.ENV_VAR (importing launchjax here: no)


def machine() -> dict:
    """What the numbers were measured on."""
    import jax

    return {
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "jax": jax.__version__,
        "device": str(jax.devices()[0]),
    }


def time_calls(fn, *args, repeats: int = 20) -> dict:
    """Median/min/max wall time [s] of `fn(*args)` (blocked until ready) over `repeats`."""
    import jax

    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        samples.append(time.perf_counter() - start)
    return {
        "median_s": statistics.median(samples),
        "min_s": min(samples),
        "max_s": max(samples),
        "repeats": repeats,
    }


def compile_time(jitted, *args) -> tuple[float, object]:
    """Seconds to lower and compile `jitted` for `args` (no execution), and the executable."""
    start = time.perf_counter()
    compiled = jitted.lower(*args).compile()
    return time.perf_counter() - start, compiled


def emit(record: dict) -> None:
    """Print one machine-readable JSON line."""
    print(json.dumps(record | {"machine": machine()}), flush=True)


def child_stdout(script: str, payload, env: dict | None = None) -> str:
    """Standard output of ``python -m benchmarks.SCRIPT --child JSON`` (`payload` as JSON) in a
    fresh interpreter at the repository root, with `env` added to this process's
    environment; raises if it fails. Each script's `--child` runs one measurement there."""
    cmd = [sys.executable, "-m", f"benchmarks.{script}", "--child", json.dumps(payload)]
    proc = subprocess.run(
        cmd, cwd=ROOT, env=os.environ | (env or {}), stdout=subprocess.PIPE, text=True, check=True
    )
    return proc.stdout


def child_runs(script: str, payload, processes: int) -> list:
    """The last JSON line of each of `processes` runs of `child_stdout(script, payload)`, one
    after another, sharing a new persistent compilation cache (the first compiles, the
    others load its programs)."""
    with tempfile.TemporaryDirectory(prefix=f"launchjax-{script}-") as cache:
        outs = [child_stdout(script, payload, {CACHE_ENV: cache}) for _ in range(processes)]
    return [json.loads(out.strip().splitlines()[-1]) for out in outs]
