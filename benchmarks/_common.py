"""Shared helpers of the benchmark scripts: machine record, timing, JSON lines."""

from __future__ import annotations

import json
import os
import platform
import statistics
import time

import jax


def machine() -> dict:
    """What the numbers were measured on."""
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
