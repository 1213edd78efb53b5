"""blfquad: barrier-Lyapunov-function controllers for quadrotors and Euler–Lagrange systems.

The public API, re-exported explicitly.  Roles (``docs/architecture.md``): plants in
:mod:`blfquad.models`, controllers in :mod:`blfquad.controllers`, references in
:mod:`blfquad.references`, sensors in :mod:`blfquad.sensors`, missions and
worlds in :mod:`blfquad.scenarios`, the engine in :mod:`blfquad.sim`, metrics, tables and
figures in :mod:`blfquad.analysis`, flying and measuring missions in :mod:`blfquad.studies`,
the thesis's reproduction in :mod:`blfquad.thesis` (``reproduce``) and its rendering in
:mod:`blfquad.report`.  Array layouts are documented in :mod:`blfquad.layout`.
"""

from ._cache import configure as _configure_cache
from ._lazy import lazy_exports

_configure_cache()  # before any compiled module: Numba reads its cache folder once

# The public API by module, listed once: ``__all__``, ``dir()`` and the lazy imports derive from
# it.  Names are imported on first use (PEP 562): ``import blfquad`` stays light, so the
# ``blfquad`` command's heavy imports (Numba, the compiled modules) happen inside its ``main``,
# where Ctrl-C ends with one line and exit code 130.
_API = {
    ".config": ("ConfigError",),
    ".controllers.base": ("Command", "Controller"),
    ".controllers.blf": ("AsymmetricBLF", "SymmetricBLF"),
    ".controllers.geometric": ("GeometricController",),
    ".controllers.open_loop": ("ConstantWrench",),
    ".controllers.pid": ("ComputedTorquePID",),
    ".controllers.robust": ("BLFNominalController", "FullStateBLFAdaptiveController",
                            "FullStateBLFController", "FullStateBLFNominalController",
                            "RobustGains", "RSBAdaptiveController", "RSBController",
                            "SMCController"),
    ".sensors.state": ("QuadrotorSensor", "Sensor"),
    ".models.manipulator": ("ManipulatorConfig", "ManipulatorPlant"),
    ".models.quadrotor": ("Payload", "QuadrotorConfig", "QuadrotorPlant", "load_vehicle"),
    ".models.rotors": ("RotorAllocator",),
    ".references.euler_lagrange": ("SinusoidReference",),
    ".references.polynomial": ("MinimumJerkSegments", "MinimumSnapTrajectory"),
    ".references.quadrotor": ("CircleReference", "HoverReference"),
    ".sim.result": ("BatchResult", "EventRecord", "Outcome", "OutcomeKind", "Saturation",
                    "SimResult"),
    ".sim.simulate": ("Event", "Limits", "simulate", "simulate_batch", "simulate_many"),
    ".report.html": ("build_html", "write_report"),
    ".thesis.reproduction": ("reproduce",),
}
_WHERE = {name: module for module, names in _API.items() for name in names}
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)


__version__ = "0.2.0"

__all__ = sorted(_WHERE)
