"""Quadrotor controllers by name, as scenario files and the command line refer to them."""

from __future__ import annotations

from .base import Controller
from .c_law import FullStateBLFCController, RSBCController
from .cbf import CBFController
from .geometric import GeometricController
from .mpc import MPCController
from .robust import (
                     BLFNominalController,
                     FullStateBLFAdaptiveController,
                     FullStateBLFController,
                     FullStateBLFFunnelController,
                     FullStateBLFNominalController,
                     RSBAdaptiveController,
                     RSBController,
                     RSBFunnelController,
                     SMCController,
)
from .saturation import FullStateBLFAWController, RSBAWController

QUADROTOR_CONTROLLERS: dict[str, type[Controller]] = {
    "rsb": RSBController,
    "smc": SMCController,
    "geometric": GeometricController,
    "fsblf": FullStateBLFController,
    "blf-nominal": BLFNominalController,
    "fsblf-nominal": FullStateBLFNominalController,
    "cbf": CBFController,
    "mpc": MPCController,
    "rsb-adaptive": RSBAdaptiveController,
    "fsblf-adaptive": FullStateBLFAdaptiveController,
    "rsb-funnel": RSBFunnelController,
    "fsblf-funnel": FullStateBLFFunnelController,
    "rsb-aw": RSBAWController,
    "fsblf-aw": FullStateBLFAWController,
    "rsb-c": RSBCController,
    "fsblf-c": FullStateBLFCController,
}

DESCRIPTIONS = {
    "rsb": "robust symmetric BLF, position + attitude bounds (thesis ch. 3)",
    "smc": "sliding-mode control with the RSB's surfaces and bounds (thesis baseline)",
    "geometric": "geometric SE(3) tracking (Lee et al. 2010, RotorS gains)",
    "fsblf": "full-state robust BLF: position, attitude, velocity and Euler-rate bounds "
             "(thesis ch. 4)",
    "blf-nominal": "the ch. 3 BLF without its robust input (rho = 0): same surfaces, barriers, "
                   "nominal model",
    "fsblf-nominal": "the ch. 4 full-state BLF without its robust input (rho = 0)",
    "cbf": "CBF-QP safety filter (exponential CBFs of the position tube, OSQP) over geometric; "
           "Python-level, slower",
    "mpc": "linear MPC of the position error, bounds as state constraints (OSQP); "
           "Python-level, slower",
    "rsb-adaptive": "the ch. 3 RSB with its switching gain rho adapted online (unknown bounds; "
                    "docs/adaptive.md)",
    "fsblf-adaptive": "the ch. 4 full-state BLF with its switching gain rho adapted online "
                      "(docs/adaptive.md)",
    "rsb-funnel": "rsb with time-varying (funnel) bounds k(t) from [bounds.schedule] "
                  "(docs/funnel.md)",
    "fsblf-funnel": "fsblf with time-varying (funnel) bounds k(t) from [bounds.schedule]",
    "rsb-aw": "RSB with a thrust-saturation auxiliary system (Chen-Ge-Ren-style anti-windup "
              "through the rotor allocation; docs/actuator_limits.md)",
    "fsblf-aw": "full-state BLF with the same thrust-saturation auxiliary system",
    "rsb-c": "rsb flown by its C99 float32 port (csrc/blf_law.c, the Crazyflie app's law; "
             "needs a C compiler)",
    "fsblf-c": "fsblf flown by its C99 float32 port (needs a C compiler)",
}


def register(name: str, cls: type[Controller], description: str) -> None:
    """Add a controller defined above this floor under ``name`` (e.g. an adapter's, which
    registers its names when it is imported: the registry imports nothing of it).

    Raises
    ------
    ValueError
        ``name`` is taken by another class, or ``cls`` is not a quadrotor controller.
    """
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise ValueError(f"register: {name!r} must name a Controller subclass, got {cls!r}")
    if getattr(cls, "plant_kind", None) != "quadrotor":
        raise ValueError(f"register: {name!r} ({cls.__name__}) is not a quadrotor controller "
                         f"(plant_kind {getattr(cls, 'plant_kind', None)!r})")
    known = QUADROTOR_CONTROLLERS.get(name)
    if known is not None and known is not cls:
        raise ValueError(f"register: the name {name!r} is taken by {known.__name__}")
    QUADROTOR_CONTROLLERS[name] = cls
    DESCRIPTIONS[name] = description
