"""The bare reference the benches compare with: a compiled RK4 loop of an 18-state quadrotor.

Rigid body (position, velocity, quaternion, body rates) with four first-order rotors, written
as scalar code with direct calls, no controller, no sensor, no recording, no checks: the
closest a fixed-step 1 kHz RK4 of this plant gets to the machine's limit.  Ratios printed by
the benches (``bench_realtime.py``, ``bench_batch.py``) are against :func:`bare_seconds_per_step`
measured in the same process.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from blfquad.layout import SOA_BLOCK
from blfquad.models.quadrotor import (
    QuadrotorPlant,
    quadrotor_block_deriv,
    quadrotor_block_post_step,
    quadrotor_deriv,
)
from blfquad.sim.engine import rk4_step


@njit(cache=True)
def _bare_deriv(x, w, p, out):
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    wx, wy, wz = x[10], x[11], x[12]
    f = 0.0
    tx = ty = tz = 0.0
    for i in range(4):
        fi = p[0] * x[13 + i] * x[13 + i]
        f += fi
        tx += p[2 + i] * fi
        ty += p[6 + i] * fi
        tz += p[10 + i] * fi
    r02 = 2.0 * (qx * qz + qw * qy)
    r12 = 2.0 * (qy * qz - qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    m = p[1]
    out[0], out[1], out[2] = x[3], x[4], x[5]
    out[3] = f * r02 / m
    out[4] = f * r12 / m
    out[5] = f * r22 / m - 9.81
    out[6] = -0.5 * (qx * wx + qy * wy + qz * wz)
    out[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[8] = 0.5 * (qw * wy + qz * wx - qx * wz)
    out[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    out[10] = (tx - (p[15] - p[16]) * wy * wz) / p[14]
    out[11] = (ty - (p[16] - p[14]) * wz * wx) / p[15]
    out[12] = (tz - (p[14] - p[15]) * wx * wy) / p[16]
    for i in range(4):
        out[13 + i] = (w[i] - x[13 + i]) / 0.0125


@njit(cache=True)
def bare_rk4(x, w, p, n, dt):
    """``n`` RK4 steps of size ``dt`` in place on ``x`` (17 floats used of the 18-state layout)."""
    nx = 17
    k1, k2, k3, k4, xt = np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx)
    for _ in range(n):
        _bare_deriv(x, w, p, k1)
        for i in range(nx):
            xt[i] = x[i] + 0.5 * dt * k1[i]
        _bare_deriv(xt, w, p, k2)
        for i in range(nx):
            xt[i] = x[i] + 0.5 * dt * k2[i]
        _bare_deriv(xt, w, p, k3)
        for i in range(nx):
            xt[i] = x[i] + dt * k3[i]
        _bare_deriv(xt, w, p, k4)
        for i in range(nx):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        nq = 1.0 / np.sqrt(x[6] ** 2 + x[7] ** 2 + x[8] ** 2 + x[9] ** 2)
        for i in range(6, 10):
            x[i] *= nq
    return x[2]


def cpu_best(fn, n: int = 5) -> float:
    """Smallest process CPU time (s) of ``n`` calls of ``fn`` after one warm-up call."""
    fn()
    best = float("inf")
    for _ in range(n):
        t = time.process_time()
        fn()
        best = min(best, time.process_time() - t)
    return best


def cpu_rounds(fns: dict, rounds: int = 7) -> dict:
    """Process CPU seconds of each of ``fns``'s calls, ``rounds`` times, after one warm-up call
    each: every round calls each in turn, so a drift in the machine's speed (it moves by up to
    1.8 times within a day here) changes one round's numbers alike, and their per-round ratios
    less than ratios of bests taken minutes apart.  Returns ``{name: [s per round]}``."""
    for fn in fns.values():
        fn()
    out: dict = {name: [] for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            t = time.process_time()
            fn()
            out[name].append(time.process_time() - t)
    return out


def bare_run(n_steps: int = 20000):
    """One call of the bare loop's ``n_steps`` from a hover-like state, as a function."""
    x0 = np.zeros(18)
    x0[2], x0[6] = 1.0, 1.0
    x0[13:17] = 540.0
    w = x0[13:17].copy()
    p = np.r_[8.5e-6, 1.0, np.full(15, 0.01)]
    return lambda: bare_rk4(x0.copy(), w, p, n_steps, 1e-3)


def bare_seconds_per_step(n_steps: int = 20000) -> float:
    """CPU seconds per step of the bare loop (best of 5)."""
    return cpu_best(bare_run(n_steps)) / n_steps


def plant_seconds_per_step(n_steps: int = 20000) -> float:
    """CPU seconds per step (best of 5) of blfquad's own Pelican plant under the engine's RK4
    step, called directly in one compiled loop: no controller, sensor, recording or checks.

    The floor of any blfquad flight of this plant: its derivative carries what the bare one
    leaves out (rotor drag and rolling moments, a COM offset, the full inertia tensor, rotor
    efficiencies), so the engine's overhead is what a flight costs beyond this."""
    plant = QuadrotorPlant("pelican")
    x0 = plant.hover_state(np.array([0.0, 0.0, 1.0]))
    w = x0[13:17].copy()
    pp = plant.params()
    return cpu_best(lambda: _plant_rk4(x0.copy(), w, pp, n_steps, 1e-3)) / n_steps


@njit(cache=True)
def _plant_rk4(x, w, pp, n, dt):
    nx = x.shape[0]
    k1, k2, k3, k4, xt = np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx)
    for k in range(n):
        rk4_step(quadrotor_deriv, k * dt, dt, x, w, pp, k1, k2, k3, k4, xt)
    return x[2]


@njit(cache=True)
def _block_plant_rk4(x, w, pp, n, dt):
    nx = x.shape[0]
    k1, k2, k3, k4, xt = np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx), np.empty(nx)
    for k in range(n):
        rk4_step(quadrotor_block_deriv, k * dt, dt, x, w, pp, k1, k2, k3, k4, xt)
        quadrotor_block_post_step(x, pp)
    return x[2]


def block_plant_seconds_per_step(n_steps: int = 2000) -> float:
    """CPU seconds per vehicle-step (best of 5) of the same plant as :func:`plant_seconds_per_step`
    integrated as one structure-of-arrays block of ``layout.SOA_BLOCK`` vehicles, as the block
    kernel integrates it (``quadrotor_block_deriv`` and ``quadrotor_block_post_step``): the floor
    of a block flight of this plant."""
    plant = QuadrotorPlant("pelican")
    x0 = plant.hover_state(np.array([0.0, 0.0, 1.0]))
    lanes = lambda v: np.repeat(v, SOA_BLOCK)  # noqa: E731 - every lane the same vehicle
    x, w, pp = lanes(x0), lanes(x0[13:17]), lanes(plant.params())
    return cpu_best(lambda: _block_plant_rk4(x.copy(), w, pp, n_steps, 1e-3)) / (
        n_steps * SOA_BLOCK)
