"""One gradient check again, compiled as users compile it: with XLA's default optimisation.

The suite compiles with LLVM's backend optimisation off (`conftest.py`), which halves its
compile time; users and the benchmarks keep XLA's default. The two are different programs,
and they can differ by more than round-off. Found 2026-12-18 (jaxlib 0.10.2, launchjax's XLA
flags): with `LaunchVehicle.phase_end` written with `lax.cond` instead of `jnp.where`, the
reverse-mode gradient of `test_grad_through_staging_matches_finite_differences` was 1.1e-4
off (relative) at optimisation level 0 and right at levels 1 and 2, and right at level 0
without launchjax's whole-loop flag (`launchjax.xla_flags`); the flights were the same. With
the lift-off condition reading the pad's environment from `LaunchVehicle.flight_constants`
(2026-12-18), the same gradient was 1e-4 off at level 0 with or without that flag, and right
(the same to 9 digits as before the change) at levels 1, 2 and the default. So the staging
gradient check (events, staging, the checkpointed adjoint) runs here, in a subprocess under
``XLA_FLAGS=`` (XLA's defaults plus launchjax's own flags), and the suite's own level-0 run
of it is skipped.
"""

import os
import pathlib
import subprocess
import sys

import pytest

HERE = pathlib.Path(__file__).resolve().parent


@pytest.mark.slow
def test_staging_gradient_under_xla_default_optimisation():
    test = HERE / "test_launch_vehicle.py"
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(test)]
    command += ["-k", "test_grad_through_staging_matches_finite_differences"]
    env = os.environ | {"XLA_FLAGS": ""}  # conftest.py keeps a set XLA_FLAGS, even empty
    proc = subprocess.run(command, env=env, capture_output=True, text=True, cwd=HERE.parent)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "1 passed" in proc.stdout
