"""Test-session settings, applied before anything imports JAX.

The suite is bound by XLA compilation (hundreds of distinct programs, each run a few times),
so it compiles with LLVM's backend optimisation off: measured on the Falcon 9 ascent, compile
26.6 s -> 12.2 s and a warm flight 42 ms -> 63 ms. Results agree to round-off; the
benchmarks and users keep XLA's default. Subprocesses (the CLI tests, the notebook kernels,
the benchmark smoke runs) inherit it through the environment. Set XLA_FLAGS yourself to
test with other flags (e.g. XLA_FLAGS= for XLA's defaults).
"""

import os

os.environ.setdefault("XLA_FLAGS", "--xla_backend_optimization_level=0")
