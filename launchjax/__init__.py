"""launchjax: a JAX-accelerated, differentiable 6DOF trajectory engine for launch vehicles.

Importing launchjax turns on JAX's float64 mode (``jax_enable_x64``): ECI positions of
~6.4e6 m cannot be held in float32. `simulate` checks that it is still on and raises
otherwise, so a user never gets silent float32 results.

The public API is what this module re-exports; the submodules `frames`, `quaternion` and
`numerics` are public as modules (pure functions).

Importing launchjax also sets ``EQX_ON_ERROR=nan`` unless it is set (or equinox was imported
first), so that its compiled programs can be kept in JAX's persistent compilation cache
(`enable_compilation_cache`; why, and what it changes: `launchjax.cache`).

Importing launchjax also creates JAX's CPU client with one thread for its programs, unless
``LAUNCHJAX_CPU_THREADS`` says otherwise or JAX's backends already exist: launchjax's small,
loop-heavy programs run faster so (why, measured, and how to change it: `launchjax.threads`).
It creates the client with three flags added to ``XLA_FLAGS`` (for the jaxlib versions they
were measured with, unless the variable names them; the variable is restored afterwards): every
loop compiled as one function (a Falcon 9 flight 6x faster), no YNNPACK library calls for small
matrix products (which would keep a loop from being one function), and XLA's older CPU kernel
generator (faster compiles); why, and how to change them: `launchjax.xla_flags`.
"""

from launchjax import cache as _cache  # first: equinox reads EQX_ON_ERROR when it is imported

_cache.default_error_mode()

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from launchjax import threads as _threads  # before anything creates JAX's CPU client
from launchjax import xla_flags as _xla_flags

with _xla_flags.applied():  # XLA_FLAGS += launchjax's flags while the client is made
    _threads.configure()  # LAUNCHJAX_CPU_THREADS (default 1): the size of XLA's CPU pool

_cache.enable_if_requested()  # LAUNCHJAX_CACHE_DIR=DIR set: on in any process (after the flags)

from launchjax import constants as constants
from launchjax import frames as frames
from launchjax import numerics as numerics
from launchjax import orbit as orbit
from launchjax import quaternion as quaternion
from launchjax import stats as stats
from launchjax.aero import AbstractAerodynamics as AbstractAerodynamics
from launchjax.aero import AirData as AirData
from launchjax.aero import AxisymmetricTables as AxisymmetricTables
from launchjax.aero import CompositeAerodynamics as CompositeAerodynamics
from launchjax.aero import ConstantDrag as ConstantDrag
from launchjax.aero import NoAerodynamics as NoAerodynamics
from launchjax.aero import RateDamping as RateDamping
from launchjax.aero import WindAxisTables as WindAxisTables
from launchjax.atmosphere import AbstractAtmosphere as AbstractAtmosphere
from launchjax.atmosphere import AtmosphereState as AtmosphereState
from launchjax.atmosphere import ExponentialAtmosphere as ExponentialAtmosphere
from launchjax.atmosphere import USStandardAtmosphere1976 as USStandardAtmosphere1976
from launchjax.atmosphere import Vacuum as Vacuum
from launchjax.cache import enable_compilation_cache as enable_compilation_cache
from launchjax.dispersions import Correlation as Correlation
from launchjax.dispersions import Dispersion as Dispersion
from launchjax.dispersions import DispersionError as DispersionError
from launchjax.dispersions import DispersionSet as DispersionSet
from launchjax.dispersions import LogNormal as LogNormal
from launchjax.dispersions import Normal as Normal
from launchjax.dispersions import Occurrence as Occurrence
from launchjax.dispersions import TruncatedNormal as TruncatedNormal
from launchjax.dispersions import Uniform as Uniform
from launchjax.dynamics import Diagnostics as Diagnostics
from launchjax.dynamics import FlightState as FlightState
from launchjax.dynamics import evaluate as evaluate
from launchjax.dynamics import vector_field as vector_field
from launchjax.environment import AbstractEarthShape as AbstractEarthShape
from launchjax.environment import EllipsoidEarth as EllipsoidEarth
from launchjax.environment import Environment as Environment
from launchjax.environment import FlatEarth as FlatEarth
from launchjax.events import AbstractEvent as AbstractEvent
from launchjax.events import AltitudeCrossing as AltitudeCrossing
from launchjax.events import Apogee as Apogee
from launchjax.events import ConditionEvent as ConditionEvent
from launchjax.events import EventRecord as EventRecord
from launchjax.events import GroundImpact as GroundImpact
from launchjax.events import IncidenceLimit as IncidenceLimit
from launchjax.frames import WGS84 as WGS84
from launchjax.frames import Ellipsoid as Ellipsoid
from launchjax.gravity import AbstractGravity as AbstractGravity
from launchjax.gravity import J2Gravity as J2Gravity
from launchjax.gravity import PointMassGravity as PointMassGravity
from launchjax.gravity import UniformGravity as UniformGravity
from launchjax.gravity import ZonalGravity as ZonalGravity
from launchjax.initial import initial_state as initial_state
from launchjax.massprops import AbstractMassProperties as AbstractMassProperties
from launchjax.massprops import LinearMassProperties as LinearMassProperties
from launchjax.massprops import RigidMassProperties as RigidMassProperties
from launchjax.montecarlo import FlightModel as FlightModel
from launchjax.montecarlo import Limits as Limits
from launchjax.montecarlo import MonteCarlo as MonteCarlo
from launchjax.montecarlo import MonteCarloResult as MonteCarloResult
from launchjax.montecarlo import SampleStatus as SampleStatus
from launchjax.montecarlo_config import load_campaign as load_campaign
from launchjax.motor import EngData as EngData
from launchjax.motor import EngError as EngError
from launchjax.motor import SolidMotor as SolidMotor
from launchjax.motor import read_eng as read_eng
from launchjax.rocket import RailLaunchSite as RailLaunchSite
from launchjax.rocket import RailState as RailState
from launchjax.rocket import Rocket as Rocket
from launchjax.rocket import RocketAerodynamics as RocketAerodynamics
from launchjax.scenario import Scenario as Scenario
from launchjax.scenario import ScenarioError as ScenarioError
from launchjax.scenario import load_scenario as load_scenario
from launchjax.simulate import SOLVERS as SOLVERS
from launchjax.simulate import STEP_CONTROLS as STEP_CONTROLS
from launchjax.simulate import ReplayAdjoint as ReplayAdjoint
from launchjax.simulate import Tolerance as Tolerance
from launchjax.simulate import simulate as simulate
from launchjax.trajectory import FlightStatus as FlightStatus
from launchjax.trajectory import Trajectory as Trajectory
from launchjax.vehicle import AbstractVehicle as AbstractVehicle
from launchjax.vehicle import Loads as Loads
from launchjax.vehicle import RigidBody as RigidBody
from launchjax.wind import AbstractWind as AbstractWind
from launchjax.wind import ConstantWind as ConstantWind
from launchjax.wind import DirectionalWindProfile as DirectionalWindProfile
from launchjax.wind import LinearShearWind as LinearShearWind
from launchjax.wind import NoWind as NoWind
from launchjax.wind import WindProfile as WindProfile

__version__ = "0.1.0"
