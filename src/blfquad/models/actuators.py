"""Actuator stages for plants driven directly by their generalised forces."""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L


@njit(cache=True)
def _clip_torque(u, ap, u_in, sat):
    n = u.shape[0]
    clipped = False
    excess = 0.0
    for i in range(n):
        lim = ap[i]
        v = min(max(u[i], -lim), lim)
        if v != u[i]:
            clipped = True
            excess += (u[i] - v) ** 2
        u_in[i] = v
    sat[L.SAT_CALLS] += 1.0
    if clipped:
        sat[L.SAT_STEPS] += 1.0
        sat[L.SAT_SUM] += np.sqrt(excess)


class DirectTorque:
    """Joint torques passed to the plant, optionally clipped to ``±limit`` (N·m).

    Parameters
    ----------
    n : int
        Degrees of freedom.
    limit : float or array_like, default inf
        Torque limit of each joint, N·m.
    """

    command_level = "joint_torque"

    def __init__(self, n: int, limit=np.inf):
        self.n_command = self.n_input = int(n)
        self.limit = np.broadcast_to(np.asarray(limit, float), (self.n_input,)).copy()
        if np.any(self.limit <= 0) or np.any(np.isnan(self.limit)):
            raise ValueError(f"DirectTorque.limit must be > 0, got {limit}")

    @property
    def fn(self):
        return _clip_torque

    def params(self) -> np.ndarray:
        return self.limit.copy()
