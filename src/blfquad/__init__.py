"""blfquad: barrier-Lyapunov-function controllers for quadrotors and Euler–Lagrange systems.

The public API, re-exported explicitly.  Roles (``docs/architecture.md``): plants in
:mod:`blfquad.models`, controllers in :mod:`blfquad.controllers`, references in
:mod:`blfquad.references`, sensors and disturbances in :mod:`blfquad.disturbances`, missions and
worlds in :mod:`blfquad.scenarios`, the engine in :mod:`blfquad.sim`, metrics, tables and
figures in :mod:`blfquad.analysis`, flying and measuring missions in :mod:`blfquad.studies`.  Array layouts are documented in :mod:`blfquad.layout`.
"""

from ._cache import configure as _configure_cache

_configure_cache()  # before any compiled module: Numba reads its cache folder once

from .config import ConfigError
from .controllers.base import Command, Controller
from .controllers.blf import AsymmetricBLF, SymmetricBLF
from .controllers.geometric import GeometricController
from .controllers.open_loop import ConstantWrench
from .controllers.pid import ComputedTorquePID
from .controllers.robust import (BLFNominalController, FullStateBLFController,
                                 FullStateBLFNominalController, RobustGains, RSBController,
                                 SMCController)
from .disturbances.sensors import QuadrotorSensor, Sensor
from .models.manipulator import ManipulatorConfig, ManipulatorPlant
from .models.quadrotor import Payload, QuadrotorConfig, QuadrotorPlant, load_vehicle
from .models.rotors import RotorAllocator
from .references.euler_lagrange import SinusoidReference
from .references.polynomial import MinimumJerkSegments, MinimumSnapTrajectory
from .references.quadrotor import CircleReference, HoverReference
from .sim.result import BatchResult, EventRecord, Outcome, OutcomeKind, Saturation, SimResult
from .sim.simulate import Event, Limits, simulate, simulate_batch, simulate_many

__version__ = "0.1.0"

__all__ = [
    "AsymmetricBLF", "BatchResult", "BLFNominalController", "FullStateBLFController",
    "FullStateBLFNominalController", "CircleReference", "Command", "ComputedTorquePID",
    "ConfigError", "ConstantWrench", "Controller", "Event", "EventRecord", "GeometricController",
    "HoverReference", "Limits", "ManipulatorConfig", "ManipulatorPlant", "MinimumJerkSegments",
    "MinimumSnapTrajectory", "Outcome", "OutcomeKind", "Payload", "QuadrotorConfig",
    "QuadrotorPlant", "QuadrotorSensor", "RobustGains", "RotorAllocator", "RSBController",
    "Saturation", "Sensor", "SimResult", "SinusoidReference", "SMCController", "SymmetricBLF",
    "load_vehicle", "simulate", "simulate_batch", "simulate_many",
]
