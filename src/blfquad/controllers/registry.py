"""Quadrotor controllers by name, as scenario files and the command line refer to them."""

from __future__ import annotations

from .base import Controller
from .cbf import CBFController
from .geometric import GeometricController
from .mpc import MPCController
from .robust import (BLFNominalController, FullStateBLFController, FullStateBLFNominalController,
                     RSBController, SMCController)

QUADROTOR_CONTROLLERS: dict[str, type[Controller]] = {
    "rsb": RSBController,
    "smc": SMCController,
    "geometric": GeometricController,
    "fsblf": FullStateBLFController,
    "blf-nominal": BLFNominalController,
    "fsblf-nominal": FullStateBLFNominalController,
    "cbf": CBFController,
    "mpc": MPCController,
}

DESCRIPTIONS = {
    "rsb": "robust symmetric BLF, position + attitude bounds (thesis ch. 3)",
    "smc": "sliding-mode control with the RSB's surfaces and bounds (thesis baseline)",
    "geometric": "geometric SE(3) tracking (Lee et al. 2010, RotorS gains)",
    "fsblf": "full-state robust BLF: position, attitude, velocity and Euler-rate bounds (thesis ch. 4)",
    "blf-nominal": "the ch. 3 BLF without its robust input (rho = 0): same surfaces, barriers, nominal model",
    "fsblf-nominal": "the ch. 4 full-state BLF without its robust input (rho = 0)",
    "cbf": "CBF-QP safety filter (exponential CBFs of the position tube, OSQP) over geometric; "
           "Python-level, slower",
    "mpc": "linear MPC of the position error, bounds as state constraints (OSQP); "
           "Python-level, slower",
}

# laws that take the mission's error bounds as their k_p, k_q
_TAKES_BOUNDS = ("rsb", "smc", "fsblf", "blf-nominal", "fsblf-nominal")
# laws that take only the position bounds (as k_p)
_TAKES_POSITION_BOUNDS = ("cbf", "mpc")


def make_quadrotor_controller(name: str, bounds=None, overrides: dict | None = None) -> Controller:
    """Build controller ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`QUADROTOR_CONTROLLERS`.
    bounds : object with ``position`` and ``attitude`` (3 each), optional
        The mission's error bounds; the BLF laws take them as ``k_p``, ``k_q`` (and SMC too,
        since its switching gain and the comparison use the same numbers).
    overrides : dict, optional
        Constructor keywords (gains); unknown keys raise ``TypeError`` naming them.
    """
    try:
        cls = QUADROTOR_CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r} (known: {sorted(QUADROTOR_CONTROLLERS)})") from None
    kw = dict(overrides or {})
    if bounds is not None and name in _TAKES_BOUNDS:
        kw.setdefault("k_p", tuple(bounds.position))
        kw.setdefault("k_q", tuple(bounds.attitude))
    if bounds is not None and name in _TAKES_POSITION_BOUNDS:
        kw.setdefault("k_p", tuple(bounds.position))
    return cls(**kw)
