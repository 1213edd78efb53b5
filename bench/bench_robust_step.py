"""Per-call cost of the robust step (RSB) and of its pieces (issue #29).

Times, in one process, compiled loops that call on the same ``M`` inputs (hover states with
random tilts, rates and position errors, a circle reference, ``t`` advancing 1 ms per call):

* ``robust_step`` (the RSB with a 10 % uncertainty, thesis ρ form: every term runs; the
  RSB flies it as ``static_robust_body``, the same law compiled without the funnel and adaptive
  blocks; the full compile and ``static_robust_step``, the wrapper that hands a direct caller's
  arrays to it borrowed, are timed beside it), each called as the engine calls a role (on
  borrowed arrays, ``sim.scratch.borrowed``), and ``geometric_step`` (the reference of the
  ratios) called as the issue timed it, on reference-counted arrays (as flown, on borrowed
  arrays, it is timed too: about 37 % of that here),
* each helper ``robust_step`` calls, alone, on the inputs it sees there (rotation and Euler
  angles, the ρ_q factors and their eigen-solves, the command-filter transition, the attitude
  error and its rate, ``W`` and its inverse, the desired attitude, the attitude model),
* ``robust_step`` with parts switched off through its parameters (``E_q = 0``: no ``ΔC``
  norms; the lumped ρ form: no ρ_q factors; ``robust = 0``: no Δν at all, the nominal BLF),
  whose differences to the full step are those parts' cost inside it.

It ends with the target (``robust_step`` ≤ 200 ns, i.e. 2.33x the 86 ns ``geometric_step`` of
the issue) met or not and, if not, the floor of a bit-identical step from this run's numbers:
the nominal law plus the four eigen-solves of ρ_q's factors.

Repeats are interleaved (every variant once per round), and the min and median over rounds of
the ns per call are printed, with every variant's ratio to ``geometric_step`` of the same run.
The numbers are CPU time per call (``time.process_time_ns``) and change with the load; compare
the ratios.

Usage: ``python bench/bench_robust_step.py [--rounds N]``
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from numba import carray, njit

from blfquad import layout as L
from blfquad.controllers import robust as rb
from blfquad.controllers.attitude import (
    attitude_el_model_sc,
    attitude_error_rate_scaled,
    attitude_error_scaled,
    desired_attitude,
    euler_rate_matrix,
    euler_rates,
    inv3,
    sym3_eig_bounds,
    unit_coriolis_sc,
)
from blfquad.controllers.geometric import GeometricController, geometric_step
from blfquad.controllers.robust import RSBController, command_filter_transition, robust_step
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.quadrotor import CircleReference
from blfquad.rotations import quat_to_rot, rot_to_euler
from blfquad.sim.scratch import borrowed, stack_f64

M = 1000  # distinct inputs, cycled


def inputs(seed: int = 29):
    """``(t, Y, Rf)``: ``M`` times (s), states (M, 17) and references (M, 18)."""
    rng = np.random.default_rng(seed)
    plant = QuadrotorPlant("pelican")
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
    t = np.arange(M) * 1e-3
    Rf = np.array([ref.evaluate(ti) for ti in t])
    Y = np.zeros((M, L.QX_N))
    for k in range(M):
        y = plant.hover_state(Rf[k, :3])
        y[:3] += rng.normal(0.0, 0.05, 3)
        y[3:6] = Rf[k, 3:6] + rng.normal(0.0, 0.1, 3)
        q = np.r_[1.0, rng.normal(0.0, 0.05, 3)]  # tilts of a few degrees
        y[L.QX_Q0:L.QX_Q0 + 4] = q / np.linalg.norm(q)
        y[L.QX_W0:L.QX_W0 + 3] = rng.normal(0.0, 0.3, 3)
        Y[k] = y
    return t, Y, Rf


@njit
def loop_step(fn, n, t, Y, Rf, cp, mem, u, e):
    """``fn`` called ``n`` times as the engine calls a role: on borrowed arrays."""
    acc = 0.0
    m = t.shape[0]
    for i in range(n):
        k = i % m
        y, r = Y[k], Rf[k]
        fn(t[k] + (i // m) * m * 1e-3, borrowed(y), borrowed(r), borrowed(cp), borrowed(mem),
           borrowed(u), borrowed(e))
        acc += u[0] + u[1]
    return acc


@njit
def loop_step_counted(fn, n, t, Y, Rf, cp, mem, u, e):
    """:func:`loop_step` on arrays Numba reference-counts, as the issue timed the steps (its
    ``geometric_step`` figure, the reference of the ratios here; in flight the engine borrows)."""
    acc = 0.0
    m = t.shape[0]
    for i in range(n):
        k = i % m
        fn(t[k] + (i // m) * m * 1e-3, Y[k], Rf[k], cp, mem, u, e)
        acc += u[0] + u[1]
    return acc


@njit
def loop_euler(n, Y):
    R = carray(stack_f64(9), (3, 3))
    eul = carray(stack_f64(3), (3,))
    acc = 0.0
    for i in range(n):
        y = Y[i % Y.shape[0]]
        quat_to_rot(y[L.QX_Q0:L.QX_Q0 + 4], R)
        rot_to_euler(R, eul)
        acc += eul[0] + eul[2]
    return acc


@njit
def loop_euler_rates(n, E, Y):
    out = carray(stack_f64(3), (3,))
    acc = 0.0
    for i in range(n):
        k = i % Y.shape[0]
        euler_rates(E[k, 0], E[k, 1], Y[k, L.QX_W0:L.QX_W0 + 3], out)
        acc += out[0] + out[2]
    return acc


@njit
def loop_model(n, E, QD, inertia):
    J = carray(stack_f64(9), (3, 3))
    C = carray(stack_f64(9), (3, 3))
    acc = 0.0
    for i in range(n):
        k = i % E.shape[0]
        attitude_el_model_sc(np.sin(E[k, 0]), np.cos(E[k, 0]), np.sin(E[k, 1]),
                             np.cos(E[k, 1]), QD[k], inertia, J, C)
        acc += J[0, 0] + C[1, 2]
    return acc


@njit
def loop_rho_q(n, E, QD, Js, inertia, E_q):
    fac = carray(stack_f64(2), (2,))
    acc = 0.0
    for i in range(n):
        k = i % E.shape[0]
        rb.rho_q_factors_sc(E_q, Js[k], np.sin(E[k, 0]), np.cos(E[k, 0]), np.sin(E[k, 1]),
                            np.cos(E[k, 1]), QD[k], inertia, fac)
        acc += fac[0] + fac[1]
    return acc


@njit
def loop_unit_coriolis(n, E, QD):
    C = carray(stack_f64(9), (3, 3))
    acc = 0.0
    for i in range(n):
        k = i % E.shape[0]
        sf, cf, st, ct = np.sin(E[k, 0]), np.cos(E[k, 0]), np.sin(E[k, 1]), np.cos(E[k, 1])
        for a in range(3):
            unit_coriolis_sc(sf, cf, st, ct, QD[k], a, C)
            acc += C[0, 1] + C[2, 2]
    return acc


@njit
def loop_eig_solves(n, Ms, which, m):
    """Eigen-solves of ρ_q's factors on the step's own matrices (``Ms[k]`` (4, 3, 3): ``J̄(q)``
    and the three ``C_kᵀC_k``; ``which`` λ_min for the first, λ_max for the others): ``m = 4``
    staged in one call, as the step does them, or ``m = 1``, the first alone."""
    ev = carray(stack_f64(4), (4,))
    acc = 0.0
    for i in range(n):
        sym3_eig_bounds(Ms[i % Ms.shape[0]], which, m, ev)
        acc += ev[0] + ev[m - 1]
    return acc


@njit
def loop_eig_one_by_one(n, Ms1, which):
    """The same four solves one after another, each alone (``Ms1[k, a]`` (1, 3, 3)): the same
    numbers, the step's way before the solves were staged."""
    ev = carray(stack_f64(1), (1,))
    acc = 0.0
    for i in range(n):
        for a in range(4):
            sym3_eig_bounds(Ms1[i % Ms1.shape[0], a], which[a:], 1, ev)
            acc += ev[0]
    return acc


@njit
def loop_filter(n, w, zeta, dt):
    Phi = carray(stack_f64(4), (2, 2))
    acc = 0.0
    for i in range(n):
        command_filter_transition(w, zeta, dt * (1.0 + 1e-12 * (i & 1)), Phi)
        acc += Phi[0, 0] + Phi[1, 0]
    return acc


@njit
def loop_att_err(n, RDs, Rs, EOM, c):
    out = carray(stack_f64(3), (3,))
    out2 = carray(stack_f64(3), (3,))
    acc = 0.0
    for i in range(n):
        k = i % Rs.shape[0]
        attitude_error_scaled(RDs[k], Rs[k], c, out)
        attitude_error_rate_scaled(RDs[k], Rs[k], EOM[k], c, out2)
        acc += out[0] + out2[1]
    return acc


@njit
def loop_w_inv(n, E, ED):
    W = carray(stack_f64(9), (3, 3))
    Wd = carray(stack_f64(9), (3, 3))
    Wi = carray(stack_f64(9), (3, 3))
    acc = 0.0
    for i in range(n):
        k = i % E.shape[0]
        euler_rate_matrix(ED[k, 0], ED[k, 1], Wd)
        euler_rate_matrix(E[k, 0], E[k, 1], W)
        inv3(W, Wi)
        acc += Wi[0, 1] + Wd[1, 2]
    return acc


@njit
def loop_desired(n, F, Rf):
    Rd = carray(stack_f64(9), (3, 3))
    eul = carray(stack_f64(3), (3,))
    acc = 0.0
    for i in range(n):
        k = i % F.shape[0]
        desired_attitude(F[k, 0], F[k, 1], F[k, 2], Rf[k, L.QR_YAW], Rd)
        rot_to_euler(Rd, eul)
        acc += eul[0] + eul[1]
    return acc


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--calls", type=int, default=100_000)
    args = ap.parse_args()
    plant = QuadrotorPlant("pelican")
    cfg = plant.config
    law = RSBController(mass=cfg.total_mass(), inertia=cfg.inertia, E_p=0.1, E_q=0.1)
    cp = law.params()
    geo = GeometricController()
    gcp = geo.params()
    t, Y, Rf = inputs()
    n = args.calls
    # the helpers' inputs, as robust_step builds them from (t, Y, Rf)
    Rs = np.zeros((M, 3, 3))
    E = np.zeros((M, 3))
    QD = np.zeros((M, 3))
    for k in range(M):
        quat_to_rot(Y[k, L.QX_Q0:L.QX_Q0 + 4], Rs[k])
        rot_to_euler(Rs[k], E[k])
        euler_rates(E[k, 0], E[k, 1], Y[k, L.QX_W0:L.QX_W0 + 3], QD[k])
    inertia = cp[rb._JBAR:rb._JBAR + 3].copy()
    Js = np.zeros((M, 3, 3))
    Cm = np.zeros((3, 3))
    for k in range(M):
        attitude_el_model_sc(np.sin(E[k, 0]), np.cos(E[k, 0]), np.sin(E[k, 1]), np.cos(E[k, 1]),
                             QD[k], inertia, Js[k], Cm)
    F = np.array([[0.3, -0.2, cfg.total_mass() * 9.81]]) + np.random.default_rng(1).normal(
        0.0, 0.5, (M, 3))
    RDs = np.zeros((M, 3, 3))
    ED = np.zeros((M, 3))
    for k in range(M):
        desired_attitude(F[k, 0], F[k, 1], F[k, 2], Rf[k, L.QR_YAW], RDs[k])
        rot_to_euler(RDs[k], ED[k])
    EOM = np.random.default_rng(2).normal(0.0, 0.2, (M, 3))
    E_q = float(cp[rb._EQ])
    Cs = np.zeros((M, 3, 3, 3))  # the unit Coriolis matrices C_k the step takes norms of
    for k in range(M):
        sc = np.sin(E[k, 0]), np.cos(E[k, 0]), np.sin(E[k, 1]), np.cos(E[k, 1])
        for a in range(3):
            unit_coriolis_sc(*sc, QD[k], a, Cs[k, a])
    Ms = np.zeros((M, 4, 3, 3))  # what the step hands sym3_eig_bounds: J̄ and the C_kᵀC_k
    Ms[:, 0] = Js
    Ms[:, 1:] = np.einsum("kaij,kaib->kajb", Cs, Cs)
    which = np.array([0.0, 1.0, 1.0, 1.0])
    Ms1 = Ms.reshape(M, 4, 1, 3, 3).copy()
    u, e = np.zeros(L.QU_N), np.zeros(L.QE_N)

    step = law.step_fn  # what the RSB flies: static_robust_body (no funnel, no adaptation)

    def rsb():
        return loop_step(step, n, t, Y, Rf, cp, law.initial_memory(), u, e)

    def full():
        return loop_step(robust_step, n, t, Y, Rf, cp, law.initial_memory(), u, e)

    def wrapper():
        return loop_step(rb.static_robust_step, n, t, Y, Rf, cp, law.initial_memory(), u, e)

    def geometric():
        return loop_step_counted(geometric_step, n, t, Y, Rf, gcp, np.zeros(1), u, e)

    def geometric_flown():
        return loop_step(geometric_step, n, t, Y, Rf, gcp, np.zeros(1), u, e)

    def ablated(**over):
        """``robust_step`` with one part switched off through its parameters: the difference
        to the full step is that part's cost inside the step (shared terms included)."""
        acp = RSBController(mass=cfg.total_mass(), inertia=cfg.inertia,
                            **{"E_p": 0.1, "E_q": 0.1, **over}).params()

        def run():
            return loop_step(step, n, t, Y, Rf, acp, law.initial_memory(), u, e)
        return run

    def nominal():
        ncp = cp.copy()
        ncp[rb._ROB] = 0.0
        return loop_step(step, n, t, Y, Rf, ncp, law.initial_memory(), u, e)

    variants = {
        "robust_step (RSB)": rsb,
        "  robust_step, full compile": full,
        "  static_robust_step (its wrapper)": wrapper,
        "geometric_step": geometric,
        "  geometric_step, as flown (borrowed)": geometric_flown,
        "robust_step, E_q = 0 (no ΔC norms)": ablated(E_q=0.0),
        "robust_step, lumped ρ (no ρ_q factors)": ablated(rho_form="lumped"),
        "robust_step, no Δν (nominal BLF)": nominal,
        "quat_to_rot + rot_to_euler": lambda: loop_euler(n, Y),
        "euler_rates": lambda: loop_euler_rates(n, E, Y),
        "attitude_el_model_sc (J, C)": lambda: loop_model(n, E, QD, inertia),
        "rho_q_factors_sc": lambda: loop_rho_q(n, E, QD, Js, inertia, E_q),
        "  λ_min(J̄) alone": lambda: loop_eig_solves(n, Ms, which, 1),
        "  3 x unit_coriolis": lambda: loop_unit_coriolis(n, E, QD),
        "  the 4 eigen-solves (λ_min J, 3 norms)": lambda: loop_eig_solves(n, Ms, which, 4),
        "    the same, one by one": lambda: loop_eig_one_by_one(n, Ms1, which),
        "command_filter_transition": lambda: loop_filter(n, float(cp[rb._FW]),
                                                         float(cp[rb._FZ]), 1e-3),
        "attitude_error(_rate)_scaled": lambda: loop_att_err(n, RDs, Rs, EOM, 0.5),
        "euler_rate_matrix x2 + inv3": lambda: loop_w_inv(n, E, ED),
        "desired_attitude + rot_to_euler": lambda: loop_desired(n, F, Rf),
    }
    for f in variants.values():  # compile and warm
        f()
    times: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(args.rounds):
        for name, f in variants.items():
            t0 = time.process_time_ns()
            f()
            times[name].append((time.process_time_ns() - t0) / n)
    gmin = min(times["geometric_step"])
    gmed = statistics.median(times["geometric_step"])
    print(f"ns per call, {args.rounds} interleaved rounds of {n} calls; ratios to geometric_step "
          "of this run")
    print(f"{'variant':38s} {'min ns':>8s} {'median':>8s} {'min/geo':>8s} {'med/geo':>8s}")
    for name, ts in times.items():
        lo, med = min(ts), statistics.median(ts)
        print(f"{name:38s} {lo:8.1f} {med:8.1f} {lo / gmin:8.2f} {med / gmed:8.2f}")
    floor(times, gmin)


TARGET_RATIO = 200.0 / 86.0  # issue #29: robust_step <= 200 ns where geometric_step took 84-88


def floor(times: dict[str, list[float]], gmin: float) -> None:
    """Print whether the target is met and, if not, what stands in its way, from this run."""
    best = {k: min(v) for k, v in times.items()}
    rsb = best["robust_step (RSB)"]
    nominal = best["robust_step, no Δν (nominal BLF)"]
    lumped = best["robust_step, lumped ρ (no ρ_q factors)"]
    eig = best["  the 4 eigen-solves (λ_min J, 3 norms)"]
    target = TARGET_RATIO * gmin
    print(f"\ntarget: robust_step <= 200 ns at geometric_step's 86 ns, i.e. <= {TARGET_RATIO:.2f}"
          f" x geometric_step = {target:.0f} ns in this run; measured {rsb:.0f} ns "
          f"({rsb / gmin:.2f}x): {'met' if rsb <= target else 'NOT met'}")
    if rsb > target:
        print(f"  why: the law without its robust input (nominal BLF, the same step with ρ = 0) "
              f"already costs {nominal:.0f} ns ({nominal / gmin:.2f}x), the lumped ρ form (no "
              f"ρ_q factors) {lumped:.0f} ns; the thesis form's ρ_q factors add "
              f"{rsb - lumped:.0f} ns, of which their four symmetric 3x3 eigen-solves "
              f"(λ_min(J̄(q)) and ‖C_k(q, q̇)‖₂, k = 0..2: functions of the state, not constant "
              f"per flight; each an arccos and a cos; staged so their chains overlap) are "
              f"{eig:.0f} ns alone.  A step that keeps "
              f"the law's numbers bit for bit costs at least nominal + those = "
              f"{nominal + eig:.0f} ns ({(nominal + eig) / gmin:.2f}x), "
              f"{'above' if nominal + eig > target else 'below'} the target.")


if __name__ == "__main__":
    main()
