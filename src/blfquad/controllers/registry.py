"""Quadrotor controllers by name, as scenario files and the command line refer to them."""

from __future__ import annotations

from .base import Controller
from .geometric import GeometricController
from .robust import FullStateBLFController, RSBController, SMCController

QUADROTOR_CONTROLLERS: dict[str, type[Controller]] = {
    "rsb": RSBController,
    "smc": SMCController,
    "geometric": GeometricController,
    "fsblf": FullStateBLFController,
}

DESCRIPTIONS = {
    "rsb": "robust symmetric BLF, position + attitude bounds (thesis ch. 3)",
    "smc": "sliding-mode control with the RSB's surfaces and bounds (thesis baseline)",
    "geometric": "geometric SE(3) tracking (Lee et al. 2010, RotorS gains)",
    "fsblf": "full-state robust BLF: position, attitude, velocity and Euler-rate bounds (thesis ch. 4)",
}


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
    if bounds is not None and name in ("rsb", "smc", "fsblf"):
        kw.setdefault("k_p", tuple(bounds.position))
        kw.setdefault("k_q", tuple(bounds.attitude))
    return cls(**kw)
