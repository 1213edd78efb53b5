"""Do the theorem's assumptions hold for the true plant along a flight?

The robust BLF theorems (thesis ch. 3 and 4) guarantee the bounds only under

* Assumption 2: ``|m̄/m − 1| ≤ E_p`` and ``‖J⁻¹(q) J̄(q) − I‖ ≤ E_q`` for the *true* mass and
  inertia, with and without each payload;
* feasible initial errors (inside their bounds);
* robust gains that dominate the uncertainty: the printed "disturbance bounds" ``δ̄_p``,
  ``δ̄_q`` must bound ``m⁻¹(‖ḡ − g‖ + ‖d_p‖)`` and ``‖J⁻¹(d_q + ΔC q̇)‖``.

:func:`check_assumptions` evaluates each on the true plant (which the controller never sees)
along a recorded run: ``d_p = τ_p − m p̈ − g`` and ``d_q = Wᵀ(τ_b − I ω̇ − ω × I ω)`` with the
actual thrust vector ``τ_p = R T e3``, the rotor moments ``τ_b`` about O and the accelerations
from the plant's own derivative, so everything the controller's model leaves out (rotor drag
and wind, COM-offset torques, inertia mismatch) is counted.  Composite inertia is taken about the
composite COM; the Coriolis term uses its diagonal.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from numba import njit, types
from numba.core.types import FunctionType

from .. import layout as L
from ..controllers.attitude import attitude_el_model, euler_rate_matrix, euler_rates, inv3
from ..controllers.robust import RHO_FORMS, rho_p_bound, rho_q_bound, rho_q_factors
from ..models.quadrotor import GRAVITY
from ..models.rotors import allocation_matrix
from ..rotations import quat_to_euler_np, quat_to_rot_np
from ..sim.engine import DERIV_SIG


@dataclass(frozen=True)
class AssumptionItem:
    """One checked condition.

    Attributes
    ----------
    name : str
        What is checked, e.g. ``"mass ratio, carrying B2"``.
    holds : bool
    value, limit : float
        The measured quantity and the limit it must not exceed.
    detail : str
        One plain sentence with the numbers.
    """

    name: str
    holds: bool
    value: float
    limit: float
    detail: str


@dataclass(frozen=True)
class AssumptionReport:
    """The assumption check of one run; ``holds`` only if every item holds."""

    controller: str
    items: list = field(default_factory=list)

    @property
    def holds(self) -> bool:
        return all(i.holds for i in self.items)

    def lines(self) -> list[str]:
        """Plain-language lines, failing items first."""
        head = (f"{self.controller}: the theorem's assumptions hold along this flight"
                if self.holds else
                f"{self.controller}: the theorem's assumptions FAIL on part of this flight; the "
                f"guarantee does not cover that part")
        items = sorted(self.items, key=lambda i: i.holds)
        return [head] + [f"  [{'ok' if i.holds else 'FAILS'}] {i.detail}" for i in items]

    def as_dict(self) -> dict:
        return dict(controller=self.controller, holds=self.holds,
                    items=[dict(name=i.name, holds=i.holds, value=i.value, limit=i.limit,
                                detail=i.detail) for i in self.items])


def _fmt(v) -> str:
    return "(" + ", ".join(f"{float(x):.4g}" for x in v) + ")"


def _phase_label(cfg) -> str:
    names = [p.name for p in cfg.payloads]
    text = "carrying " + " + ".join(names) if names else "without payload"
    cable = getattr(cfg, "cable", None)  # a cable payload (models.slung): a disturbance in d_p
    if cable is not None and cable.attached:
        text += f", {cable.name} hooked on its cable (a disturbance)"
    return text


def check_assumptions(mission, controller, result) -> AssumptionReport:
    """Check Assumption 2, the initial errors and the disturbance bounds along ``result``.

    Parameters
    ----------
    mission : Mission
        Gives the true plant configuration in each payload phase.
    controller : RSBController, SMCController or another robust law
        Must have ``gains`` (:class:`~blfquad.controllers.robust.RobustGains`); controllers
        without a theorem get an empty report.
    result : SimResult
        The recorded flight.

    For an adaptive law (``rsb-adaptive``, ``fsblf-adaptive``) the report holds the initial
    errors and the proof obligations of :func:`adaptive_obligations` instead of Assumption 2 and
    the printed bounds, which its argument does not use.
    """
    gains = getattr(controller, "gains", None)
    if gains is None or not hasattr(gains, "E_p"):
        return AssumptionReport(controller.name, [])
    items = []
    mbar = gains.mass
    Jbar = np.asarray(gains.inertia)
    phases = mission.payload_phases()
    c1p = c1q = 0.0  # largest |m̄/m − 1| and ‖J⁻¹J̄ − I‖ flown (the adaptive law's c_1)
    bq_min = np.inf  # smallest λ_min(sym(J⁻¹J̄)) flown (the adaptive law's b̲_q)
    for a, b, cfg in phases:
        if result.n == 0 or a >= result.t[-1]:
            continue
        m = cfg.total_mass()
        ratio = abs(mbar / m - 1.0)
        c1p = max(c1p, ratio)
        label = _phase_label(cfg)
        items.append(AssumptionItem(
            f"mass ratio, {label}", ratio <= gains.E_p, ratio, gains.E_p,
            f"Assumption 2, mass, {label} ({a:g}-{b:g} s): |m̄/m − 1| = |{mbar:g}/{m:.3f} − 1| "
            f"= {ratio:.3f} {'≤' if ratio <= gains.E_p else '>'} E_p = {gains.E_p:g}"))
        Ib = cfg.inertia_about_com()
        sel = (result.t >= a) & (result.t < b)
        eul = quat_to_euler_np(result.x[sel][:, L.QX_QUAT]) if np.any(sel) else np.zeros((1, 3))
        # J(q)⁻¹ J̄(q) at up to 200 attitudes of the phase, all at once
        samples = eul[:: max(1, len(eul) // 200)]
        W = np.empty((len(samples), 3, 3))
        for i, (phi, theta, _) in enumerate(samples):
            euler_rate_matrix(phi, theta, W[i])
        Wt = W.transpose(0, 2, 1)
        G = np.linalg.solve(Wt @ Ib @ W, Wt @ np.diag(Jbar) @ W)
        worst = float(np.max(np.linalg.norm(G - np.eye(3), 2, axis=(1, 2))))
        sym = 0.5 * (G + G.transpose(0, 2, 1))
        bq_min = min(bq_min, float(np.min(np.linalg.eigvalsh(sym)[:, 0])))
        c1q = max(c1q, worst)
        items.append(AssumptionItem(
            f"inertia ratio, {label}", worst <= gains.E_q, worst, gains.E_q,
            f"Assumption 2, inertia, {label} ({a:g}-{b:g} s): max of ‖J⁻¹J̄ − I‖ = {worst:.3f} "
            f"{'≤' if worst <= gains.E_q else '>'} E_q = {gains.E_q:g} (J̄ = diag{_fmt(Jbar)}, "
            f"true diag(I) = {_fmt(np.diag(Ib))} kg m²)"))
    # initial errors
    if result.n:
        # the law's bounds at the start (a funnel law's k(0), not its steady k)
        k = controller.error_bounds_at([result.t[0]])[1][0, :L.QE_N]
        ratio0 = float(np.max(np.abs(result.e[0, :L.QE_N]) / k))
        items.append(AssumptionItem(
            "initial errors", ratio0 < 1.0, ratio0, 1.0,
            f"initial errors: largest |e(0)|/bound = {ratio0:.3f} {'<' if ratio0 < 1 else '≥'} 1"))
        dp, dq, bp, bq = lumped_disturbances(mission, controller, result)
        rp, rq = dp / bp, dq / bq
        kp, kq = int(np.argmax(rp)), int(np.argmax(rq))
        items.append(AssumptionItem(
            "outer-loop uncertainty bound", float(rp[kp]) <= 1.0, float(rp[kp]), 1.0,
            f"outer-loop bound ({gains.rho_form} ρ_p): m⁻¹(‖ḡ − g‖ + ‖d_p‖) reaches "
            f"{dp[kp]:.3g} m/s² where ρ_p assumes {bp[kp]:.3g} (largest ratio {rp[kp]:.2f}, "
            f"median {np.median(rp):.2f}; ≤ 1 is required)"))
        items.append(AssumptionItem(
            "inner-loop uncertainty bound", float(rq[kq]) <= 1.0, float(rq[kq]), 1.0,
            f"inner-loop bound ({gains.rho_form} ρ_q): ‖J⁻¹(d_q + ΔC q̇)‖ reaches "
            f"{dq[kq]:.3g} rad/s² where ρ_q assumes {bq[kq]:.3g} (largest ratio {rq[kq]:.2f}, "
            f"median {np.median(rq):.2f}; ≤ 1 is required)"))
    if getattr(controller, "adaptive", False):
        # an adaptive law's argument needs neither Assumption 2's E nor the printed bounds
        # (docs/adaptive.md): its own obligations replace them, the initial errors stay
        items = [i for i in items if i.name == "initial errors"]
        if np.isfinite(bq_min):
            items += adaptive_obligations(gains, c1p, c1q, bq_min)
    return AssumptionReport(controller.name, items)


def adaptive_obligations(gains, c1_p: float, c1_q: float, b_q_min: float) -> list[AssumptionItem]:
    """The proof obligations of the adaptive switching gain (``docs/adaptive.md``) that the
    flight's true plant decides.

    Parameters
    ----------
    gains : RobustGains
    c1_p, c1_q : float
        The input-gain mismatch flown: largest ``|m̄/m − 1|`` and ``‖J⁻¹J̄ − I‖``.
    b_q_min : float
        Smallest ``λ_min(sym(J⁻¹(q) J̄(q)))`` flown.

    Returns
    -------
    list of AssumptionItem
        1. the inner loop's input gain is positive definite, ``b̲_q > 0``;
        2. per loop, the input-gain term ``(b − 1)ν̄`` is covered by an adapted regressor
           (``γ_1 > 0``, or no mismatch);
        3. per loop, the boundary-layer residual ``ε c_1 ‖ν̄‖`` is dominated where the barrier
           needs it: ``2 ε c_1 < Λ1,i k_i`` on every axis (value: the largest ratio, < 1).
    """
    items = [AssumptionItem(
        "adaptive: inner input gain", b_q_min > 0.0, b_q_min, 0.0,
        f"adaptive law, obligation 1: smallest λ_min(sym(J⁻¹J̄)) = {b_q_min:.3f} "
        f"{'>' if b_q_min > 0 else '≤'} 0")]
    for loop, c1, eps, lam, k, rate in (
            ("p", c1_p, gains.eps_p, gains.lambda1_p, gains.position_bound, gains.adapt_rate_p),
            ("q", c1_q, gains.eps_q, gains.lambda1_q, gains.attitude_bound, gains.adapt_rate_q)):
        covered = rate[1] > 0.0 or c1 == 0.0
        items.append(AssumptionItem(
            f"adaptive: regressor ‖ν̄_{loop}‖ adapted", covered, float(rate[1]), 0.0,
            f"adaptive law, obligation 2 ({loop}): the input-gain mismatch c_1 = {c1:.3f} needs "
            f"adapt_rate_{loop}[1] > 0, it is {rate[1]:g}"))
        ratio = float(np.max(2.0 * eps * c1 / (np.asarray(lam) * np.asarray(k))))
        items.append(AssumptionItem(
            f"adaptive: layer residual, {loop}", ratio < 1.0, ratio, 1.0,
            f"adaptive law, obligation 3 ({loop}): max over axes of 2 ε c_1 / (Λ1 k) = "
            f"2·{eps:g}·{c1:.3f} / min(Λ1 k) = {ratio:.3g} {'<' if ratio < 1 else '≥'} 1"))
    return items


def lumped_disturbances(mission, controller, result) -> tuple[np.ndarray, ...]:
    """The lumped uncertainty terms along a run and what the law assumes of them, shape (N,)
    each: ``m⁻¹(|m̄ − m| g + ‖d_p‖)`` (m/s²) and ``‖J⁻¹(d_q + ΔC q̇)‖`` (rad/s²) on the true
    plant, evaluated at every recorded sample with the configuration in force at that time,
    then the law's bounds of the same terms (:func:`uncertainty_bounds`).
    """
    gains = controller.gains
    plant = mission.plant
    n = result.n
    dp = np.zeros(n)
    dq = np.zeros(n)
    R_all = np.ascontiguousarray(quat_to_rot_np(result.x[:, L.QX_QUAT]))
    eul_all = np.ascontiguousarray(quat_to_euler_np(result.x[:, L.QX_QUAT]))
    Jbar = np.ascontiguousarray(gains.inertia, dtype=float)
    X = np.ascontiguousarray(result.x)
    t = np.ascontiguousarray(result.t)
    for a, b, cfg in mission.payload_phases():
        sel = np.nonzero((result.t >= a) & (result.t < b if b < mission.spec.duration else True))[0]
        if sel.size == 0:
            continue
        Ib = np.ascontiguousarray(cfg.inertia_about_com(), dtype=float)
        _lumped_kernel()(plant.deriv, t, X, sel, plant.pack(cfg),
                     np.ascontiguousarray(allocation_matrix(cfg), dtype=float),
                     float(cfg.total_mass()), float(cfg.gravity), float(gains.mass), Ib,
                     np.ascontiguousarray(np.diag(Ib)), Jbar, R_all, eul_all, dp, dq)
    return dp, dq, *uncertainty_bounds(controller, result)


@functools.cache
def _lumped_kernel():
    """:func:`_lumped_rows` compiled once for any plant derivative of the engine's signature
    (a dispatcher passed as a plain argument is typed by its identity: a new compile, and a new
    cache entry, in every process)."""
    V, M, F = types.float64[::1], types.float64[:, ::1], types.float64
    sig = types.void(FunctionType(DERIV_SIG), V, M, types.int64[::1], V, M, F, F, F, M, V, V,
                     types.float64[:, :, ::1], M, V, V)
    return njit(sig, cache=True)(_lumped_rows)


def _lumped_rows(deriv, t, X, rows, pp, A, m, g, mbar, Ib, Idiag, Jbar, R_all, eul_all, dp, dq):
    """:func:`lumped_disturbances` at the recorded ``rows`` of one payload phase (compiled:
    a Python loop over a 124 s mission's rows took seconds).  ``d_p = R (f e₃) − m v̇ − m g e₃``
    and ``d_q = Wᵀ(τ − (I_b ω̇ + ω × I_b ω))`` from the true plant's own derivative."""
    nx = X.shape[1]
    p_v, p_w, p_r = L.QX_VEL.start, L.QX_OMEGA.start, L.QX_ROTOR.start
    x, out, u = np.empty(nx), np.empty(nx), np.empty(4)
    wrench, qdot, v, rhs = np.empty(4), np.empty(3), np.empty(3), np.empty(3)
    W, J, C, Jb, Cb, Jinv = (np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)),
                             np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)))
    for k in rows:
        for i in range(nx):
            x[i] = X[k, i]
        for i in range(4):
            u[i] = x[p_r + i]
        deriv(t[k], x, u, pp, out)
        for r in range(4):
            wrench[r] = 0.0
            for c in range(4):
                wrench[r] += A[r, c] * x[p_r + c] * x[p_r + c]
        s = 0.0
        for i in range(3):
            d = wrench[0] * R_all[k, i, 2] - m * out[p_v + i] - (m * g if i == 2 else 0.0)
            s += d * d
        dp[k] = (abs(mbar - m) * g + np.sqrt(s)) / m
        wx, wy, wz = x[p_w], x[p_w + 1], x[p_w + 2]
        phi, theta = eul_all[k, 0], eul_all[k, 1]
        euler_rate_matrix(phi, theta, W)
        euler_rates(phi, theta, x[p_w:p_w + 3], qdot)
        attitude_el_model(phi, theta, qdot, Idiag, J, C)
        attitude_el_model(phi, theta, qdot, Jbar, Jb, Cb)
        iwx = Ib[0, 0] * wx + Ib[0, 1] * wy + Ib[0, 2] * wz
        iwy = Ib[1, 0] * wx + Ib[1, 1] * wy + Ib[1, 2] * wz
        iwz = Ib[2, 0] * wx + Ib[2, 1] * wy + Ib[2, 2] * wz
        gyro = (wy * iwz - wz * iwy, wz * iwx - wx * iwz, wx * iwy - wy * iwx)
        for i in range(3):
            Iwd = Ib[i, 0] * out[p_w] + Ib[i, 1] * out[p_w + 1] + Ib[i, 2] * out[p_w + 2]
            v[i] = wrench[L.QU_M0 + i] - (Iwd + gyro[i])
        for j in range(3):  # d_q + ΔC q̇
            rhs[j] = W[0, j] * v[0] + W[1, j] * v[1] + W[2, j] * v[2]
            for i in range(3):
                rhs[j] += (C[j, i] - Cb[j, i]) * qdot[i]
        inv3(J, Jinv)
        s = 0.0
        for i in range(3):
            si = Jinv[i, 0] * rhs[0] + Jinv[i, 1] * rhs[1] + Jinv[i, 2] * rhs[2]
            s += si * si
        dq[k] = np.sqrt(s)


def uncertainty_bounds(controller, result) -> tuple[np.ndarray, np.ndarray]:
    """What the law's ``ρ_p`` and ``ρ_q`` assume of the non-``ν`` uncertainty terms along
    ``result`` (m/s², rad/s²): the parts of :func:`~blfquad.controllers.robust.rho_p_bound` and
    :func:`~blfquad.controllers.robust.rho_q_bound` that do not scale with ``‖ν̄‖``."""
    g = controller.gains
    form = RHO_FORMS.index(g.rho_form)
    n = result.n
    bp = np.full(n, rho_p_bound(form, g.E_p, g.mass, GRAVITY, g.disturbance_p, 0.0)
                 * (1.0 - g.E_p))
    bq = np.empty(n)
    eul = np.ascontiguousarray(quat_to_euler_np(result.x[:, L.QX_QUAT]))
    _rho_q_rows(form, float(g.E_q), float(g.disturbance_q), eul,
                np.ascontiguousarray(result.x[:, L.QX_OMEGA]),
                np.ascontiguousarray(g.inertia, dtype=float), bq)
    return bp, bq


@njit(cache=True)
def _rho_q_rows(form, E_q, d_q, eul, omega, Jbar, bq):
    """:func:`uncertainty_bounds`' ``ρ_q`` part at every row (compiled, as above)."""
    Jb, Cb, fac, qdot = np.empty((3, 3)), np.empty((3, 3)), np.zeros(2), np.empty(3)
    for k in range(bq.shape[0]):
        phi, theta = eul[k, 0], eul[k, 1]
        euler_rates(phi, theta, omega[k], qdot)
        attitude_el_model(phi, theta, qdot, Jbar, Jb, Cb)
        rho_q_factors(E_q, Jb, phi, theta, qdot, Jbar, fac)
        bq[k] = rho_q_bound(form, E_q, d_q, 0.0,
                            np.sqrt(qdot[0] ** 2 + qdot[1] ** 2 + qdot[2] ** 2),
                            fac[0], fac[1]) * (1.0 - E_q)
