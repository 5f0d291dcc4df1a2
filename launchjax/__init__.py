"""launchjax: a JAX-accelerated, differentiable 6DOF trajectory engine for launch vehicles.

Importing launchjax turns on JAX's float64 mode (``jax_enable_x64``): ECI positions of
~6.4e6 m cannot be held in float32. Every public entry point checks that it is still on
and raises otherwise, so a user never gets silent float32 results.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from launchjax import constants as constants  # noqa: E402
from launchjax import numerics as numerics  # noqa: E402

__version__ = "0.1.0"
