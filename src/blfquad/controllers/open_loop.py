"""Open-loop command sources: for equilibria, identification and cross-checks of the plant."""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L
from .base import Controller


@njit(cache=True)
def _constant_step(t, y, r, cp, mem, u, e):
    for i in range(u.shape[0]):
        u[i] = cp[i]
    for i in range(e.shape[0]):
        e[i] = y[i] - r[i] if i < 3 else 0.0


class ConstantWrench(Controller):
    """Hold one wrench command (collective thrust N, body moments N·m) for the whole run.

    The reported error is the position error (attitude part zero): there is no feedback.
    """

    name = "constant-wrench"
    plant_kind = "quadrotor"
    command_level = "wrench"
    n_command = L.QU_N
    n_error = L.QE_N
    error_names = L.QE_NAMES

    def __init__(self, wrench=(0.0, 0.0, 0.0, 0.0)):
        super().__init__()
        self.wrench = np.asarray(wrench, float)
        if self.wrench.shape != (4,) or not np.all(np.isfinite(self.wrench)):
            raise ValueError(f"ConstantWrench.wrench must be 4 finite numbers, got {wrench!r}")

    @property
    def step_fn(self):
        return _constant_step

    def params(self):
        return self.wrench.copy()
