"""Rotor allocation: wrench (collective thrust, body moments) <-> rotor speeds, in one place.

For rotor ``i`` at hub ``r_i`` (body axes, from O) with spin ``s_i`` (+1 CCW)::

    [T, Mx, My, Mz]ᵀ = A w²,   A[:, i] = k_f [1, r_iy, -r_ix, -s_i k_m]

(moments about O).  The allocator inverts ``A``, clips ``w²`` to ``[w_min², w_max²]`` and
reports how often and by how much the wrench it delivers differs from the one commanded.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numba import njit

from .. import layout as L

class RotorGeometry(Protocol):
    """What the allocation reads of a vehicle (a :class:`~blfquad.models.quadrotor.QuadrotorConfig`
    is one): rotor hubs (m, body axes), ``k_f`` N/(rad/s)², ``k_m`` m, spins, speed limits rad/s."""

    @property
    def motor_constant(self) -> float: ...
    @property
    def moment_constant(self) -> float: ...
    @property
    def directions(self) -> tuple[int, int, int, int]: ...
    @property
    def min_rot_velocity(self) -> float: ...
    @property
    def max_rot_velocity(self) -> float: ...

    def rotor_positions(self) -> np.ndarray: ...


def allocation_matrix(cfg: RotorGeometry) -> np.ndarray:
    """``A`` (4, 4) with ``wrench = A @ w**2`` for the vehicle's rotor geometry."""
    r = cfg.rotor_positions()
    kf, km = cfg.motor_constant, cfg.moment_constant
    return kf * np.array(
        [np.ones(4), r[:, 1], -r[:, 0], -km * np.asarray(cfg.directions, float)]
    )


def pack_allocation(cfg: RotorGeometry) -> np.ndarray:
    """Allocator parameter vector (layout ``QA_*``)."""
    A = allocation_matrix(cfg)
    ap = np.zeros(L.QA_N)
    ap[L.QA_AINV] = np.linalg.inv(A).ravel()
    ap[L.QA_A] = A.ravel()
    ap[L.QA_W_MIN] = cfg.min_rot_velocity
    ap[L.QA_W_MAX] = cfg.max_rot_velocity
    return ap


@njit(cache=True)
def allocate(u, ap, w_cmd, sat):
    """Wrench command ``u`` (4,) -> rotor-speed command ``w_cmd`` (4,), clipped; updates ``sat``.

    ``sat[SAT_SUM]`` accumulates the norm of (commanded - delivered) wrench and
    ``sat[SAT_MAX]`` the largest thrust shortfall/excess in one step (N).
    """
    lo = ap[L.QA_W_MIN] ** 2
    hi = ap[L.QA_W_MAX] ** 2
    clipped = False
    for i in range(4):
        w2 = 0.0
        for j in range(4):
            w2 += ap[L.QA_AINV0 + 4 * i + j] * u[j]
        if w2 < lo:
            w2 = lo
            clipped = True
        elif w2 > hi:
            w2 = hi
            clipped = True
        w_cmd[i] = np.sqrt(w2)
    sat[L.SAT_CALLS] += 1.0
    if clipped:
        sq = 0.0
        dT = 0.0
        for i in range(4):
            d = -u[i]
            for j in range(4):
                d += ap[L.QA_A0 + 4 * i + j] * w_cmd[j] * w_cmd[j]
            sq += d * d
            if i == 0:
                dT = abs(d)
        sat[L.SAT_STEPS] += 1.0
        sat[L.SAT_SUM] += np.sqrt(sq)
        if dT > sat[L.SAT_MAX]:
            sat[L.SAT_MAX] = dT


class RotorAllocator:
    """The actuator stage of a quadrotor: wrench commands to rotor-speed commands.

    Parameters
    ----------
    config : RotorGeometry
        The vehicle's *nominal* geometry and motor constants (what the flight software knows).
    """

    n_command = 4
    n_input = 4
    command_level = "wrench"

    def __init__(self, config: RotorGeometry):
        self.config = config
        self.A = allocation_matrix(config)

    @property
    def fn(self):
        return allocate

    def params(self) -> np.ndarray:
        return pack_allocation(self.config)

    def rotor_speeds(self, wrench) -> tuple[np.ndarray, bool]:
        """Rotor speeds (rad/s) for a wrench (N, N·m) and whether they were clipped."""
        w = np.empty(4)
        sat = np.zeros(L.SAT_N)
        allocate(np.asarray(wrench, float), self.params(), w, sat)
        return w, bool(sat[L.SAT_STEPS] > 0)

    def wrench(self, rotor_speeds) -> np.ndarray:
        """Wrench (T, Mx, My, Mz) of rotor speeds (rad/s) — the forward map."""
        return self.A @ np.asarray(rotor_speeds, float) ** 2
