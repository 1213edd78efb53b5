"""Robust position + attitude co-design for quadrotors: RSB (BLF, thesis ch. 3) and its SMC twin.

One law, :func:`robust_step`, implements the thesis's controller (its body compiled a second
time without the funnel and adaptive blocks, :data:`static_robust_body`, what the static laws
fly); the sliding-mode baseline is the same law without the barrier term, so the comparison
isolates exactly what the barrier adds (the thesis compares them "for parity" with the same
sliding surfaces), and the nominal laws (:class:`BLFNominalController`,
:class:`FullStateBLFNominalController`, issue #18) are the same law without the robust input
Δν.  ``docs/robust_law.md`` derives every term; ``docs/chapter3_findings.md`` measures what they
do on the chapter-3 missions.

Outer loop (world frame, per axis ``i``)::

    z_p = p − p_d,  α_p = −Λ1p z_p + ṗ_d,  z_2p = ṗ − α_p = ż_p + Λ1p z_p
    ν̄_p = α̇_p − B_p z_p − Λ2p z_2p,   α̇_p = −Λ1p ż_p + p̈_d   (analytic from the reference)
    ν_p = ν̄_p − ρ_p sat(z_2p, ε_p),   τ_p = m̄ ν_p + m̄ g e3
    ρ_p = (E_p ‖ν̄_p‖ + m⁻¹(‖ḡ − g‖ + ‖d_p‖)) / (1 − E_p)              (thesis eq. rho_p_chap_3)

``B_p = D_p = diag(1/(k_p² − z_p²))`` for RSB and ``B_p = 0`` for SMC.  The unknown terms of
``ρ_p`` are bounded from Assumption 2 (``|m̄/m − 1| ≤ E_p``): ``m⁻¹‖ḡ − g‖ = |m̄/m − 1| g ≤ E_p g``
and ``m⁻¹ ≤ (1 + E_p)/m̄``, and the printed "disturbance bound for the outer-loop controller"
``[0, 0, 0.5]`` bounds the external force, ``‖d_p‖ ≤ 0.5`` N (chapter 4 says so in words for its
own 1.73).  So the law uses (:func:`rho_p_bound`, ``rho_form = "thesis"``)::

    ρ_p = (E_p ‖ν̄_p‖ + E_p g + (1 + E_p) ‖d̄_p‖ / m̄) / (1 − E_p)

``rho_form = "lumped"`` keeps the earlier reading, in which the printed vector bounds the whole
term ``m⁻¹(‖ḡ − g‖ + ‖d_p‖)`` in m/s² (``ρ_p = (E_p ‖ν̄_p‖ + δ̄_p)/(1 − E_p)``); it drops the
gravity mismatch (up to ``E_p g = 2.94`` m/s² for ``E_p = 0.3``), which the thesis's ``m̄ = 2``
kg on a 1.055 kg Pelican makes ``|m̄ − m| g / m ≈ 8.8`` m/s².

``sat(z, ε) = z/‖z‖`` for ``‖z‖ ≥ ε`` else ``z/ε`` (the vector saturation of the proof's cases).
``RobustGains(saturation="axis")`` flies ``sat(z_i/ε)`` per axis instead (in both loops), which
closes a gap of the chapter-4 proof's Case (i) for a non-scalar diagonal ``D_2``
(``docs/proofs.md``); the default ``"vector"`` is the thesis's law.

Inner loop (ZYX Euler angles ``q``, Euler–Lagrange attitude model of
:func:`~blfquad.controllers.attitude.attitude_el_model` with the nominal inertia ``J̄``)::

    R_d = desired_attitude(τ_p, ψ_d),   u1 = τ_p · R e3   (thrust along the current body z)
    z_q = c (R_dᵀR − RᵀR_d)^∨,   α_q = −Λ1q z_q + q̇_d,   z_2q = q̇ − α_q
    ν̄_q = α̇_q − B_q z_q − Λ2q z_2q,   α̇_q = −Λ1q ż_q + q̈_d
    ν_q = ν̄_q − ρ_q sat(z_2q, ε_q),   τ_q = J̄(q) ν_q + C̄(q, q̇) q̇,   τ_body = W⁻ᵀ τ_q
    ρ_q = (E_q ‖ν̄_q‖ + ‖J⁻¹‖(‖ΔC‖ ‖q̇‖ + ‖d_q‖)) / (1 − E_q)           (thesis eq. rho_q_chap_3)

with (:func:`rho_q_factors`, Assumption 2 ``‖J⁻¹J̄ − I‖ ≤ E_q``) ``‖J⁻¹‖ ≤ (1 + E_q)‖J̄⁻¹(q)‖``
and ``‖ΔC‖ ≤ Σ_k E_q Ī_k/(1 − E_q) ‖C_k(q, q̇)‖`` (``C`` is linear in the body inertia; ``C_k``
is the Coriolis matrix of a unit inertia on body axis ``k``; Assumption 2 forces
``|Ī_k/I_k − 1| ≤ E_q`` for a diagonal inertia), and the printed "disturbance bound for the
inner-loop controller" ``[0.01, 0.01, 0.02]`` bounding the external moment, ``‖d_q‖ ≤ 0.0245``
N·m.  ``rho_form = "lumped"``: ``ρ_q = (E_q ‖ν̄_q‖ + δ̄_q)/(1 − E_q)`` with ``δ̄_q = 0.0245``
rad/s² taken as the bound of the whole ``‖J⁻¹(d_q + ΔC q̇)‖``.

Choices the thesis leaves open, made here:

* **The attitude error is Mellinger's ½ form by default** (``c = ½``,
  ``RobustGains.attitude_error_half = True``), not the printed eq. z_q (``c = 1``, no ½): the
  thesis's own numbers fit only ``z_q ≈`` the rotation angle (its tray peak φ 7.59° inside
  ``k_q = 0.174`` rad, its pipe SMC's 21.25° "not violating" ``k_q = 0.5`` rad; without the ½
  these are ``z_q = 2 sin δ = 0.264`` and ``0.725``), see ``docs/robust_law.md``, "Which attitude
  error, and why".  :meth:`RobustGains.thesis_chapter3` and :meth:`RobustGains.chapter4` (the
  printed values) fly the printed ``c = 1``; :attr:`RobustGains.attitude_error_form` names the
  one flown.  Without the ½, ``z_q`` is about *twice* the rotation angle about each body axis, so
  ``k_q = 0.5`` bounds a rotation of about 0.25 rad, the attitude gains act on twice the angle,
  and ``ż_q ≈ 2(ω − ω_d)`` while ``z_2q = q̇ − α_q`` uses ``q̇``: the proof's step
  ``ż_q = z_2q + α_q − q̇_d`` holds to first order only with the ½ (it is then local, see below).
* ``ż_q`` is analytic, ``c (tr(RᵀR_d) I − RᵀR_d)(ω − RᵀR_d ω_d)`` (Lee et al. 2010).
* ``q̇_d, q̈_d`` of roll and pitch come from a second-order command filter on ``(φ_d, θ_d)``
  (natural frequency ``filter_frequency``, damping ``filter_damping``); yaw's come analytically
  from the reference.  The filter is discretised exactly (:func:`command_filter_transition`,
  zero-order hold on ``(φ_d, θ_d)`` over each control interval), so its samples equal the
  continuous filter's at any control rate; semi-implicit Euler, used before, is unstable at
  60 Hz for ``ω = 50`` rad/s (eigenvalue modulus 1.017).  ``q̈_d = ω²(u − x) − 2ζω ẋ`` uses the
  current command ``u``.  The desired roll and pitch depend on the closed-loop force, so there is no
  analytic derivative without differentiating the whole outer law.
* The proof treats ``ż_q`` as ``q̇ − q̇_d``; with the ½ vee-map error that holds to first order
  in the error, so the attitude guarantee is local; without the ½ it is off by a factor 2.
* ``RobustGains(inner_loop="consistent")`` (issue #23 B; default ``"printed"``, the law above bit
  for bit) removes two inconsistencies of the printed inner loop: ``z_q`` is taken against
  ``R_f = R(φ_f, θ_f, ψ_d)``, the desired attitude of the *filtered* angles whose rates are
  ``q̇_d, q̈_d`` (the printed law takes it against the unfiltered ``R_d``), and
  ``z_2q = ż_q + Λ1q z_q`` with ``ż_q = c (tr(RᵀR_f) I − RᵀR_f)(ω − RᵀR_f ω_d)``,
  ``ω_d = W(q_f) q̇_d``, the analytic rate of that same ``z_q`` (the printed
  ``z_2q = q̇ − α_q`` uses Euler rates).  Then ``V̇_1 = Σ D_i z_i (z_2,i − Λ1 z_i)`` holds
  exactly; what stays approximate is ``z̈_q ≈ q̈ − q̈_d`` in ``ν_q`` (``docs/robust_law.md``).

The chapter-4 full-state law (mode 2) replaces ``B = D`` by ``D_3 = D_2⁻¹ D`` with
``D_2 = diag(1/(k_2² − z_2²))``, ``k_2 = k̇ + Λ1 k``, and reports twelve errors.

Unknown uncertainty bounds (issue #16 part 3, ``docs/adaptive.md``): with ``cp[_ADAPT] = 1``
(:class:`RSBAdaptiveController`, :class:`FullStateBLFAdaptiveController`) each loop flies
``ρ = ρ_printed + K̂·(1, ‖ν̄‖, ‖ẋ‖²)`` with ``dK̂_i/dt = γ_i ‖z_2‖ φ_i [outside the layer] − σ K̂_i``
(:func:`adapt_gain`), the ``K̂`` kept in the controller memory and integrated at the control
rate over the actual interval.

Funnel laws (issue #16, ``docs/funnel.md``; :class:`RSBFunnelController`,
:class:`FullStateBLFFunnelController`): with the funnel block of ``cp`` on, the bounds are
``k(t) = k σ(t)`` (a schedule per loop, :mod:`blfquad.references.schedules`), and, per axis with
``a = k̇/k`` and ``κ̄ = √(a² + β)`` (Tee, Ge & Tay 2011)::

    α = −(Λ1 + κ̄) z + ṗ_d,   z_2 = ż + (Λ1 + κ̄) z,   B = D = 1/(k(t)² − z²)
    α̇ = −(Λ1 + κ̄) ż − κ̄̇ z + p̈_d,   κ̄̇ = a ȧ / κ̄,  ȧ = k̈/k − a²
    V̇_1 = −(Λ1 + κ̄ + a) D z² + D z z_2,   Λ1 + κ̄ + a ≥ Λ1 > 0

so the static proof's last line is unchanged; the full-state law adds ``−κ̄_2 z_2`` to ``ν̄``
(``κ̄_2 = √((k̇_2/k_2)² + β)``, ``k_2(t) = k̇ + (Λ1 + κ̄) k(t)``).  The proof needs ``k ∈ C²``,
``k ≥ k_min > 0`` and ``k, k̇, k̈`` bounded.  With ``σ ≡ 1`` and ``β = 0`` the law is the static
one to the bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numba import carray, njit, types

from .. import layout as L
from ..models.quadrotor import GRAVITY
from ..references.schedules import (
    SCHEDULE_SIZE,
    BoundSchedule,
    ConstantSchedule,
    kappa_bar,
    kappa_bar_many,
    schedule_eval,
)
from ..rotations import euler_to_rot, quat_to_rot, rot_to_euler
from ..sim.scratch import borrowed, stack_f64
from .attitude import (
    attitude_el_model,
    attitude_el_model_sc,
    attitude_error_rate_scaled,
    attitude_error_scaled,
    desired_attitude,
    euler_rate_matrix,
    euler_rate_matrix_sc,
    euler_rates_sc,
    inv3,
    sym3_eig_bounds,
    unit_coriolis_sc,
)
from .base import Controller, MissionLike, nominal_values, three_numbers

MODE_SMC, MODE_RSB, MODE_FULL_STATE = 0, 1, 2

#: parameter vector ``cp`` of :func:`robust_step` (:meth:`RobustGains.pack`)
ROBUST_PARAMS = L.Layout("robust.params", "parameters of robust_step (RSB, SMC, full-state BLF)", [
    L.Field("mode", (), "code", "MODE_SMC, MODE_RSB or MODE_FULL_STATE"),
    L.Field("k_p", 3, "m", "position error bound per axis"),
    L.Field("k_q", 3, "rad", "attitude error bound per axis"),
    L.Field("k_pd", 3, "m/s", "velocity error bound (full state)"),
    L.Field("k_qd", 3, "rad/s", "attitude-rate error bound (full state)"),
    L.Field("lambda1_p", 3, "1/s", "outer loop Λ1p"),
    L.Field("lambda2_p", 3, "1/s", "outer loop Λ2p"),
    L.Field("lambda1_q", 3, "1/s", "inner loop Λ1q"),
    L.Field("lambda2_q", 3, "1/s", "inner loop Λ2q"),
    L.Field("mass", (), "kg", "nominal mass m̄"),
    L.Field("inertia", 3, "kg m^2", "nominal principal inertia J̄"),
    L.Field("gravity", (), "m/s^2", "gravity the law assumes"),
    L.Field("E_p", (), "", "outer-loop uncertainty bound E_p"),
    L.Field("E_q", (), "", "inner-loop uncertainty bound E_q"),
    L.Field("eps_p", (), "m/s", "outer-loop saturation layer ε_p"),
    L.Field("eps_q", (), "rad/s", "inner-loop saturation layer ε_q"),
    L.Field("dist_p", (), "N or m/s^2", "outer-loop disturbance bound (per rho_form)"),
    L.Field("dist_q", (), "N m or rad/s^2", "inner-loop disturbance bound (per rho_form)"),
    L.Field("filter_w", (), "rad/s", "command-filter natural frequency"),
    L.Field("filter_zeta", (), "", "command-filter damping"),
    L.Field("rho_form", (), "code", "0: ρ from the thesis's equations, 1: the lumped reading"),
    L.Field("robust", (), "flag", "1: robust input Δν on, 0: off (the nominal laws)"),
    L.Field("half", (), "", "attitude-error factor c: 1 (thesis) or 0.5 (Mellinger)"),
    L.Field("sat_form", (), "code", "0: vector sat(z_2, ε) (thesis), 1: per-axis (docs/proofs.md)"),
    L.Field("inner", (), "code", "0: inner loop as printed, 1: the consistent inner loop (#23 B)"),
    L.Field("adapt", (), "flag", "1: ρ = ρ_printed + K̂·φ with K̂ adapted online"),
    L.Field("gamma_p", 3, "per φ", "outer-loop adaptation rates γ_p (φ = 1, ‖ν̄_p‖, ‖ṗ‖²)"),
    L.Field("sigma_p", (), "1/s", "outer-loop leakage σ_p"),
    L.Field("gamma_q", 3, "per φ", "inner-loop adaptation rates γ_q (φ = 1, ‖ν̄_q‖, ‖q̇‖²)"),
    L.Field("sigma_q", (), "1/s", "inner-loop leakage σ_q"),
    L.Field("funnel", (), "flag", "1: funnel terms on (κ̄, κ̄̇, k(t)); 0: the static law"),
    L.Field("funnel_beta", (), "1/s^2", "β ≥ 0 of κ̄ = √((k̇/k)² + β)"),
    L.Field("schedule_p", SCHEDULE_SIZE, "", "position-bound schedule σ_p(t) (schedules.schedule)"),
    L.Field("schedule_q", SCHEDULE_SIZE, "", "attitude-bound schedule σ_q(t)"),
    # derived by pack() from the fields above, constant per flight (issue #29): the step reads
    # them instead of recomputing them at every call; the same arithmetic, so the same bits
    L.Field("delta_inertia", 3, "kg m^2",
            "derived: δI_k = E_q Ī_k/(1 − E_q), the weights of the ΔC bound (rho_q_factors)"),
])
_MODE = ROBUST_PARAMS.offset("mode")
_KP, _KQ, _KPD, _KQD = ROBUST_PARAMS.offsets("k_p", "k_q", "k_pd", "k_qd")
_L1P, _L2P, _L1Q, _L2Q = ROBUST_PARAMS.offsets("lambda1_p", "lambda2_p", "lambda1_q", "lambda2_q")
_MBAR, _JBAR, _G = ROBUST_PARAMS.offsets("mass", "inertia", "gravity")
_EP, _EQ, _EPSP, _EPSQ = ROBUST_PARAMS.offsets("E_p", "E_q", "eps_p", "eps_q")
_DPB, _DQB = ROBUST_PARAMS.offsets("dist_p", "dist_q")
_FW, _FZ = ROBUST_PARAMS.offsets("filter_w", "filter_zeta")
_RHOF, _ROB, _HALF = ROBUST_PARAMS.offsets("rho_form", "robust", "half")
_SATF, _INNER = ROBUST_PARAMS.offsets("sat_form", "inner")
_ADAPT = ROBUST_PARAMS.offset("adapt")
_GAP, _SGP, _GAQ, _SGQ = ROBUST_PARAMS.offsets("gamma_p", "sigma_p", "gamma_q", "sigma_q")
_FUN, _FBETA = ROBUST_PARAMS.offsets("funnel", "funnel_beta")
_FSCHP, _FSCHQ = ROBUST_PARAMS.offsets("schedule_p", "schedule_q")
_DI = ROBUST_PARAMS.offset("delta_inertia")
_FUN_END = _DI  # the funnel block ends where the derived block begins
_NP = ROBUST_PARAMS.n
_V = L.QX_V0  # first velocity entry of the measurement

#: tracking error of the robust laws: the quadrotor error (RSB, SMC), then, for the full-state
#: law, its barriered auxiliary errors
FULL_STATE_ERROR = L.Layout("robust.full_state_error", "tracking error of the full-state BLF law", [
    *L.QUAD_ERROR.fields,
    L.Field("z2_pos", 3, "m/s", "outer-loop auxiliary error z_2p"),
    L.Field("z2_att", 3, "rad/s", "inner-loop auxiliary error z_2q"),
])
_E_P, _E_Q = FULL_STATE_ERROR.offsets("pos", "att")
_E_Z2P, _E_Z2Q = FULL_STATE_ERROR.offsets("z2_pos", "z2_att")
_NE_FULL = FULL_STATE_ERROR.n
RHO_THESIS, RHO_LUMPED = 0, 1
RHO_FORMS = ("thesis", "lumped")
SATURATION_FORMS = ("vector", "axis")
INNER_LOOP_FORMS = ("printed", "consistent")
#: memory of :func:`robust_step`: initialised flag, last time, command-filter states, the filter
#: inputs of the last step (held over the next interval), and the adaptive switching gain's state
#: (zero and unused unless cp[_ADAPT] = 1; what AdaptiveRobustLaw.adaptation reports), then the
#: command filter's transition for the last interval (a cache keyed by the interval)
ROBUST_MEMORY = L.Layout("robust.memory", "memory of robust_step", [
    L.Field("init", (), "flag", "1 once the first step has run"),
    L.Field("t", (), "s", "time of the last step"),
    L.Field("filter", 4, "rad, rad/s", "command-filter states (φ_d, φ̇_d, θ_d, θ̇_d)"),
    L.Field("filter_in", 2, "rad", "filter inputs (φ_d, θ_d) of the last step (zero-order hold)"),
    L.Field("K_p", 3, "per φ", "adapted outer-loop coefficients K̂_p"),
    L.Field("K_q", 3, "per φ", "adapted inner-loop coefficients K̂_q"),
    L.Field("rho_range", 4, "m/s^2, rad/s^2", "switching gains flown: ρ_p min, max, ρ_q min, max"),
    L.Field("K_max", 6, "per φ", "largest value each K̂ (p then q) reached"),
    # a cache, not state (issue #29): at a fixed control rate every interval is the same, so
    # Φ is computed once per flight instead of once per step (the same numbers by construction)
    L.Field("filter_dt", (), "s", "interval of filter_phi (0: none yet)"),
    L.Field("filter_phi", 4, "", "command-filter transition Φ(filter_dt), row-major"),
])
_M_INIT, _M_T = ROBUST_MEMORY.offsets("init", "t")
_M_F, _M_U = ROBUST_MEMORY.offsets("filter", "filter_in")
_M_KP, _M_KQ = ROBUST_MEMORY.offsets("K_p", "K_q")
_M_RHO, _M_KMAX = ROBUST_MEMORY.offsets("rho_range", "K_max")
_M_FDT, _M_PHI = ROBUST_MEMORY.offsets("filter_dt", "filter_phi")
_NMEM = ROBUST_MEMORY.n


@njit(cache=True, inline="always")
def _sat_scale(z0, z1, z2, eps):
    n = np.sqrt(z0 * z0 + z1 * z1 + z2 * z2)
    return 1.0 / n if n >= eps else 1.0 / eps


@njit(cache=True, inline="always")
def _axis_scale(z, eps):
    """Per-axis saturation ``sat(z/ε)`` as a scale on ``z``: ``1/|z|`` outside ``±ε``."""
    a = abs(z)
    return 1.0 / a if a >= eps else 1.0 / eps


@njit(cache=True, inline="always")
def barrier_gain(mode, z, z2, k, kdot, lam1):
    """Coefficient ``B`` of the barrier term ``−B z``: 0 (SMC), ``D`` (RSB), ``D_2⁻¹ D``
    (full state), for one axis with bound ``k``, rate bound ``kdot`` and ``Λ1`` gain ``lam1``."""
    if mode < MODE_RSB:
        return 0.0
    b = 1.0 / (k * k - z * z)
    if mode == MODE_FULL_STATE:
        k2 = kdot + lam1 * k
        b *= k2 * k2 - z2 * z2
    return b


@njit(cache=True, inline="always")
def _funnel_terms(cp, t, out):
    """``out = (σ_p, a_p, κ̄_p, κ̄̇_p, σ_q, a_q, κ̄_q, κ̄̇_q)`` at ``t`` (``a = k̇/k = σ̇/σ``) of the
    funnel block of ``cp``; ``(1, 0, 0, 0, …)`` when it is off (the static law)."""
    if cp[_FUN] == 0.0:
        out[:] = 0.0
        out[0] = out[4] = 1.0
        return
    sch = carray(stack_f64(3), (3,))
    for j, off in enumerate((_FSCHP, _FSCHQ)):
        schedule_eval(cp, off, t, sch)
        out[4 * j] = sch[0]
        out[4 * j + 1] = sch[1] / sch[0]
        out[4 * j + 2], out[4 * j + 3] = kappa_bar(sch[0], sch[1], sch[2], cp[_FBETA])


@njit(cache=True, inline="always")
def _kappa2(on, k, a, kdot, lam, kbd, beta):
    """``κ̄_2 = √((k̇_2/k_2)² + β)`` of the full-state funnel's ``z_2`` barrier, for one axis
    (0 unless ``on``): ``k_2 = k̇ + (Λ1 + κ̄) k`` (``k = k(t)``, ``a = k̇/k``,
    ``lam = Λ1 + κ̄``, ``kbd = κ̄̇``, the rate bound ``k̇`` constant), so
    ``k̇_2 = κ̄̇ k + (Λ1 + κ̄) a k``."""
    if not on:
        return 0.0
    k2 = kdot + lam * k
    a2 = (kbd * k + lam * a * k) / k2
    return np.sqrt(a2 * a2 + beta)


@njit(cache=True)
def command_filter_transition(wf, zeta, dt, Phi):
    """Exact transition ``Φ = exp(A dt)`` (2, 2) of the command filter,
    ``A = [[0, 1], [−ω², −2ζω]]``.

    The filter ``ẍ = ω²(u − x) − 2ζω ẋ`` with ``u`` held over ``dt`` (zero-order hold) maps
    ``(x − u, ẋ)`` by ``Φ``.  With ``a = ζω`` and ``(A + aI)² = (a² − ω²) I``::

        Φ = e^{−a dt} [c I + s (A + a I)],
        c = cos(β dt), s = sin(β dt)/β,  β = ω√(1 − ζ²)     (ζ < 1)
        c = 1,         s = dt                               (ζ = 1)
        c = cosh(γ dt), s = sinh(γ dt)/γ, γ = ω√(ζ² − 1)    (ζ > 1)

    evaluated as power series in ``x = (ζ² − 1) ω² dt²`` near ``ζ = 1`` (``|x| < 10⁻³``), so
    the three cases join smoothly, and with the exponentials combined for ``ζ > 1`` so large
    ``ω dt`` cannot overflow.  Stable (spectral radius ``e^{−ζω dt}`` or less) for every
    ``ω, ζ, dt > 0``.
    """
    a = zeta * wf
    x = (a * a - wf * wf) * dt * dt
    ad = a * dt
    if abs(x) < 1e-3:
        x2 = x * x
        ec = np.exp(-ad) * (1.0 + x / 2.0 + x2 / 24.0 + x2 * x / 720.0 + x2 * x2 / 40320.0)
        es = np.exp(-ad) * dt * (1.0 + x / 6.0 + x2 / 120.0 + x2 * x / 5040.0
                                 + x2 * x2 / 362880.0)
    elif x < 0.0:
        b = np.sqrt(-x)
        ec = np.exp(-ad) * np.cos(b)
        es = np.exp(-ad) * np.sin(b) / b * dt
    else:
        b = np.sqrt(x)
        ep, em = np.exp(b - ad), np.exp(-b - ad)
        ec = 0.5 * (ep + em)
        es = 0.5 * (ep - em) / b * dt
    Phi[0, 0] = ec + a * es
    Phi[0, 1] = es
    Phi[1, 0] = -wf * wf * es
    Phi[1, 1] = ec - a * es


@njit(cache=True)
def rho_p_bound(form, E_p, mbar, g, d_p, nu_norm):
    """Outer-loop robust gain ``ρ_p`` (m/s²) for ``‖ν̄_p‖ = nu_norm``.

    ``form = RHO_THESIS`` — eq. (rho_p_chap_3) with every term bounded from Assumption 2::

        ρ_p = (E_p ‖ν̄_p‖ + m⁻¹(‖ḡ − g‖ + ‖d_p‖)) / (1 − E_p)
            ≤ (E_p ‖ν̄_p‖ + E_p g + (1 + E_p) ‖d_p‖ / m̄) / (1 − E_p)

    since ``m⁻¹‖ḡ − g‖ = |m̄/m − 1| g ≤ E_p g`` and ``m̄/m ≤ 1 + E_p ⇒ m⁻¹ ≤ (1 + E_p)/m̄``;
    ``d_p`` (N) is the bound of the external force.
    ``form = RHO_LUMPED`` — ``(E_p ‖ν̄_p‖ + d_p) / (1 − E_p)`` with ``d_p`` (m/s²) taken as the
    bound of the whole term ``m⁻¹(‖ḡ − g‖ + ‖d_p‖)`` (the reading before issue #10).
    """
    if form == RHO_LUMPED:
        return (E_p * nu_norm + d_p) / (1.0 - E_p)
    return (E_p * nu_norm + E_p * g + (1.0 + E_p) * d_p / mbar) / (1.0 - E_p)


@njit(cache=True)
def rho_q_factors(E_q, Jbar_q, phi, theta, qdot, inertia, out):
    """The two model factors of ``ρ_q`` (thesis form) at ``(q, q̇)``.

    ``out[0]`` — bound of ``‖J⁻¹(q)‖``: ``(1 + E_q) ‖J̄⁻¹(q)‖ = (1 + E_q)/λ_min(J̄(q))``, because
    ``J⁻¹ = (J⁻¹J̄) J̄⁻¹`` and ``‖J⁻¹J̄‖ ≤ 1 + E_q`` (Assumption 2).
    ``out[1]`` — bound of ``‖ΔC(q, q̇)‖``: ``Σ_k δI_k ‖C_k(q, q̇)‖₂`` with ``C_k`` the Christoffel
    matrix of a unit inertia on body axis ``k`` and ``δI_k = E_q Ī_k / (1 − E_q)``.  ``C`` is
    linear in the body inertia, so ``ΔC = C(ΔI) = Σ_k ΔI_k C_k``; for a diagonal inertia,
    ``J⁻¹J̄ − I`` is similar to ``diag(Ī_k/I_k) − I``, so Assumption 2 gives
    ``|Ī_k/I_k − 1| ≤ E_q``, i.e. ``I_k ∈ [Ī_k/(1 + E_q), Ī_k/(1 − E_q)]`` and
    ``|ΔI_k| ≤ E_q Ī_k/(1 − E_q)``.

    ``Jbar_q`` is ``J̄(q)`` (3, 3), ``inertia`` the nominal principal inertia ``Ī`` (3,).
    """
    rho_q_factors_sc(E_q, Jbar_q, np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta), qdot,
                     inertia, out)


@njit(cache=True)
def rho_q_factors_sc(E_q, Jbar_q, sf, cf, st, ct, qdot, inertia, out):
    """:func:`rho_q_factors` from the sines and cosines of roll and pitch."""
    dI = carray(stack_f64(3), (3,))
    delta_inertia(E_q, inertia, dI)
    rho_q_factors_weighted(E_q, dI, Jbar_q, sf, cf, st, ct, qdot, out)


@njit(cache=True)
def delta_inertia(E_q, inertia, out):
    """``out[k] = δI_k = E_q Ī_k / (1 − E_q)`` (kg·m²), the bound of ``|ΔI_k|`` that weighs
    ``‖C_k‖`` in :func:`rho_q_factors` (constant per flight: :meth:`RobustGains.pack` stores it
    in ``cp``, computed by this function so the step's numbers are these)."""
    for k in range(3):
        out[k] = E_q * inertia[k] / (1.0 - E_q)


@njit(cache=True)
def rho_q_factors_weighted(E_q, dI, Jbar_q, sf, cf, st, ct, qdot, out):
    """:func:`rho_q_factors_sc` with the weights ``dI`` of :func:`delta_inertia` given."""
    # λ_min(J̄(q)) and λ_max(C_kᵀC_k), k = 0..2, solved together (sym3_eig_bounds: the numbers
    # of four solves one after another, their dependency chains overlapped)
    M = carray(stack_f64(36), (4, 3, 3))
    which = carray(stack_f64(4), (4,))
    ev = carray(stack_f64(4), (4,))
    for a in range(3):
        for b in range(3):
            M[0, a, b] = Jbar_q[a, b]
    which[0] = 0.0
    n = 1
    if E_q > 0.0:
        Ck = carray(stack_f64(9), (3, 3))
        for k in range(3):
            unit_coriolis_sc(sf, cf, st, ct, qdot, k, Ck)  # the model with inertia e_k
            for a in range(3):  # C_kᵀC_k
                for b in range(3):
                    M[k + 1, a, b] = (Ck[0, a] * Ck[0, b] + Ck[1, a] * Ck[1, b]
                                      + Ck[2, a] * Ck[2, b])
            which[k + 1] = 1.0
        n = 4
    sym3_eig_bounds(M, which, n, ev)
    out[0] = (1.0 + E_q) / ev[0]
    dC = 0.0
    for k in range(n - 1):
        dC += dI[k] * np.sqrt(max(ev[k + 1], 0.0))  # ‖C_k‖₂ = √λ_max(C_kᵀC_k)
    out[1] = dC


@njit(cache=True)
def rho_q_bound(form, E_q, d_q, nu_norm, qdot_norm, inv_J_bound, delta_C_bound):
    """Inner-loop robust gain ``ρ_q`` (rad/s²) for ``‖ν̄_q‖ = nu_norm``.

    ``form = RHO_THESIS`` — eq. (rho_q_chap_3)::

        ρ_q = (E_q ‖ν̄_q‖ + ‖J⁻¹‖ (‖ΔC‖ ‖q̇‖ + ‖d_q‖)) / (1 − E_q)

    with ``‖J⁻¹‖`` and ``‖ΔC‖`` replaced by the bounds of :func:`rho_q_factors` and ``d_q``
    (N·m) the bound of the external moment.  ``form = RHO_LUMPED`` —
    ``(E_q ‖ν̄_q‖ + d_q) / (1 − E_q)`` with ``d_q`` (rad/s²) taken as the bound of the whole
    term ``‖J⁻¹(d_q + ΔC q̇)‖``.
    """
    if form == RHO_LUMPED:
        return (E_q * nu_norm + d_q) / (1.0 - E_q)
    return (E_q * nu_norm + inv_J_bound * (delta_C_bound * qdot_norm + d_q)) / (1.0 - E_q)


_LEAK_NEGLIGIBLE = 1e-300  # 1/s: a leakage below this is integrated as σ = 0 (adapt_gain)


@njit(cache=True)
def adapt_gain(k_hat, rate, leak, drive, dt):
    """Advance one adapted coefficient ``K̂_i`` of the switching gain over ``dt`` (s).

    The law (docs/adaptive.md) is ``dK̂_i/dt = γ_i a_i − σ K̂_i`` with the drive
    ``a_i = ‖z_2‖ φ_i`` outside the boundary layer and ``a_i = 0`` inside it; the drive is
    held over the interval and the equation solved exactly::

        K̂_i(t + dt) = K̂_i e^{−σ dt} + γ_i a_i (1 − e^{−σ dt}) / σ     (σ > 0)
        K̂_i(t + dt) = K̂_i + γ_i a_i dt                               (σ ≤ 10⁻³⁰⁰)

    so for ``K̂_i ≥ 0`` and ``0 ≤ a_i ≤ A`` it stays in ``[0, max(K̂_i, γ_i A/σ)]`` at any
    ``dt`` (no step-size condition, unlike explicit Euler).

    Parameters
    ----------
    k_hat : float
        ``K̂_i`` at the start of the interval (unit of ``ρ`` over the unit of ``φ_i``).
    rate : float
        ``γ_i ≥ 0``, unit of ``K̂_i`` per (s · unit of ``a_i``).
    leak : float
        ``σ ≥ 0``, 1/s.
    drive : float
        ``a_i ≥ 0``.
    dt : float
        Interval, s; ``dt ≤ 0`` leaves ``K̂_i`` unchanged.
    """
    if dt <= 0.0:
        return k_hat
    if leak > _LEAK_NEGLIGIBLE:
        return k_hat * math.exp(-leak * dt) - rate * drive * math.expm1(-leak * dt) / leak
    # σ = 0, or so small that e^{−σ dt} = 1 in double precision: a subnormal σ loses its
    # digits in σ·dt (the semigroup property then failed, a 1.0 against 0.0 found by hypothesis)
    return k_hat + rate * drive * dt


@njit(cache=True)
def _adapted_rho(mem, cp, loop, z2, phi1, phi2, dt):
    """The adaptive part ``K̂_0 + K̂_1 φ_1 + K̂_2 φ_2`` of ``ρ`` for ``loop`` 0.0 (outer: memory
    ``_M_KP``, rates ``_GAP``, leakage ``_SGP``, layer ``ε_p``) or 1.0 (inner), after advancing
    its three ``K̂`` over ``dt``; 0 when the law does not adapt (``cp[_ADAPT] = 0``).

    ``loop`` is a float, not an int, like :func:`_track_range`'s: Numba types an int constant
    argument as a literal and compiles the function once per value (0.2 s each at a cold start)."""
    if cp[_ADAPT] == 0.0:
        return 0.0
    m0, g0, sg, eps = ((_M_KP, _GAP, _SGP, cp[_EPSP]) if loop == 0.0 else
                       (_M_KQ, _GAQ, _SGQ, cp[_EPSQ]))
    outside = _z2_outside(z2[0], z2[1], z2[2], eps, cp[_SATF] == 1.0)
    z2_norm = np.sqrt(z2[0] ** 2 + z2[1] ** 2 + z2[2] ** 2)
    a = z2_norm if outside else 0.0  # no growth inside the boundary layer
    mem[m0] = adapt_gain(mem[m0], cp[g0], cp[sg], a, dt)
    mem[m0 + 1] = adapt_gain(mem[m0 + 1], cp[g0 + 1], cp[sg], a * phi1, dt)
    mem[m0 + 2] = adapt_gain(mem[m0 + 2], cp[g0 + 2], cp[sg], a * phi2, dt)
    for i in range(3):
        j = _M_KMAX + (m0 - _M_KP) + i
        if mem[m0 + i] > mem[j]:
            mem[j] = mem[m0 + i]
    return mem[m0] + mem[m0 + 1] * phi1 + mem[m0 + 2] * phi2


@njit(cache=True)
def _track_range(mem, cp, loop, first, rho):
    """Smallest and largest switching gain ``loop`` (0.0 outer, 1.0 inner; a float, see
    :func:`_adapted_rho`) flew, in memory ``_M_RHO + 2 loop`` and the next slot (adaptive laws
    only)."""
    if cp[_ADAPT] == 0.0:
        return
    j = _M_RHO + (0 if loop == 0.0 else 2)
    if first or rho < mem[j]:
        mem[j] = rho
    if first or rho > mem[j + 1]:
        mem[j + 1] = rho


@njit(cache=True)
def _z2_outside(z0, z1, z2, eps, per_axis):
    """Whether ``z_2`` is outside the boundary layer of the saturation flown: ``‖z_2‖ ≥ ε``
    (vector) or ``max_i |z_2,i| ≥ ε`` (per axis)."""
    if per_axis:
        return max(abs(z0), max(abs(z1), abs(z2))) >= eps
    return z0 * z0 + z1 * z1 + z2 * z2 >= eps * eps


@njit(cache=True, inline="always")
def _filtered_desired(consistent, mem, psi_d, eul_d, Rd):
    """``inner_loop = "consistent"``: replace ``R_d`` and ``(φ_d, θ_d)`` by the desired attitude
    of the command filter's outputs, ``R_f = R(φ_f, θ_f, ψ_d)``, the one ``q̇_d, q̈_d`` are the
    rates of (the filter must have been advanced to now); ``"printed"``: leave them."""
    if consistent:
        eul_d[0], eul_d[1] = mem[_M_F], mem[_M_F + 2]
        euler_to_rot(eul_d[0], eul_d[1], psi_d, Rd)


@njit(cache=True, inline="always")
def _inner_z2(consistent, z, zdot, lam, qdot, qd_dot):
    """One axis of ``z_2q``: ``ż_q + Λ1q z_q`` with ``ż_q`` the analytic rate of ``z_q``
    (``consistent``), or as printed ``q̇ − α_q = q̇ − (−Λ1q z_q + q̇_d)`` with Euler rates."""
    if consistent:
        return zdot + lam * z
    return qdot - (-lam * z + qd_dot)


@njit(cache=True, inline="always")
def _advance_filter(mem, wf, zf, dt):
    """Advance the command filter's states in ``mem`` over ``dt > 0`` with the inputs held
    since the last step.  ``Φ(dt)`` is kept in ``mem`` with its ``dt`` and recomputed only when
    the interval changes: at a fixed control rate once per flight, the same numbers.  (The key
    is the interval alone: a memory serves one parameter vector, as every flight gets a fresh
    one from ``initial_memory()``.)"""
    if dt != mem[_M_FDT]:  # a new interval (the first, or a changed rate)
        Phi = carray(stack_f64(4), (2, 2))
        command_filter_transition(wf, zf, dt, Phi)
        mem[_M_FDT] = dt
        mem[_M_PHI], mem[_M_PHI + 1] = Phi[0, 0], Phi[0, 1]
        mem[_M_PHI + 2], mem[_M_PHI + 3] = Phi[1, 0], Phi[1, 1]
    p00, p01, p10, p11 = mem[_M_PHI], mem[_M_PHI + 1], mem[_M_PHI + 2], mem[_M_PHI + 3]
    for j in range(2):
        e1 = mem[_M_F + 2 * j] - mem[_M_U + j]
        x2 = mem[_M_F + 2 * j + 1]
        mem[_M_F + 2 * j] = mem[_M_U + j] + p00 * e1 + p01 * x2
        mem[_M_F + 2 * j + 1] = p10 * e1 + p11 * x2


@njit(cache=True, inline="always")
def _refuse_short(cp, mem):
    """``ValueError`` for a ``cp`` or ``mem`` shorter than the step reads and writes (compiled
    code does not check its indices, and a short memory would be written past its end)."""
    if cp.shape[0] < _NP or mem.shape[0] < _NMEM:
        raise ValueError("robust_step (and its bodies): cp or mem is shorter than "
                         "ROBUST_PARAMS.n or ROBUST_MEMORY.n (blfquad.controllers.robust)")


def _robust_body_of(static: bool):  # noqa: C901 - the body's branches (below)
    """:func:`robust_step`'s arithmetic, on arrays that are not reference-counted, compiled
    with the funnel and adaptive blocks (``static = False``) or without them (``True``: the
    laws with fixed bounds and a fixed switching gain, whose numbers those blocks do not change;
    the same operations with the blocks' "off" values written in).  ``static`` is a closure
    constant, so Numba prunes the branches it decides before typing: a first flight of a static
    law neither types nor compiles the blocks' helpers (issue #29, cold start)."""

    # one compiled function on purpose: split into three it compiled no faster, inlining more
    # helpers made it far slower to compile (docs/compile_time.md, "What did not pay")
    def body(t, y, r, cp, mem, u, e):  # noqa: C901
        _refuse_short(cp, mem)
        if static and (cp[_FUN] != 0.0 or cp[_ADAPT] != 0.0):
            raise ValueError("static_robust_step (static_robust_body): cp has the funnel or "
                             "adapt flag set; robust_step flies those laws "
                             "(blfquad.controllers.robust)")
        mode = int(cp[_MODE])
        R = carray(stack_f64(9), (3, 3))
        Rd = carray(stack_f64(9), (3, 3))
        quat_to_rot(y[L.QX_Q0:L.QX_Q0 + 4], R)
        eul = carray(stack_f64(3), (3,))
        rot_to_euler(R, eul)
        w = y[L.QX_W0:L.QX_W0 + 3]
        qdot = carray(stack_f64(3), (3,))
        # sin and cos of φ, θ once, for the Euler rates, the model, ρ_q's factors and W
        sf, cf = np.sin(eul[0]), np.cos(eul[0])
        st, ct = np.sin(eul[1]), np.cos(eul[1])
        euler_rates_sc(sf, cf, np.tan(eul[1]), ct, w, qdot)
        mbar = cp[_MBAR]
        g = cp[_G]
        # the adaptive switching gain integrates over the control interval just ended (the
        # command filter below moves mem[_M_T] on)
        first = mem[_M_INIT] == 0.0
        dt_a = 0.0 if first else t - mem[_M_T]

        # ---- outer loop --------------------------------------------------------------------
        zp = carray(stack_f64(3), (3,))
        zpd = carray(stack_f64(3), (3,))
        z2p = carray(stack_f64(3), (3,))
        nup = carray(stack_f64(3), (3,))
        # funnel (docs/funnel.md): k(t) = k σ(t), α = −(Λ1 + κ̄) z + ṗ_d, α̇ gains −κ̄ ż − κ̄̇ z;
        # with the block off, σ = 1 and κ̄ = κ̄̇ = 0 and these are the static law's numbers
        beta = cp[_FBETA]
        fs_funnel = cp[_FUN] != 0.0 and mode == MODE_FULL_STATE  # the z_2 barrier's κ̄_2 term
        fun = carray(stack_f64(8), (8,))
        if static:  # what _funnel_terms gives with the block off
            fun[:] = 0.0
            fun[0] = fun[4] = 1.0
        else:
            _funnel_terms(cp, t, fun)
        sgp, ap, kbp, kbdp = fun[0], fun[1], fun[2], fun[3]
        sgq, aq, kbq, kbdq = fun[4], fun[5], fun[6], fun[7]
        for i in range(3):
            zp[i] = y[i] - r[i]
            zpd[i] = y[L.QX_V0 + i] - r[L.QR_V0 + i]
            lam = cp[_L1P + i] + kbp
            z2p[i] = zpd[i] + lam * zp[i]
            kt = cp[_KP + i] * sgp
            b = barrier_gain(mode, zp[i], z2p[i], kt, cp[_KPD + i], lam)
            nup[i] = ((-lam * zpd[i] - kbdp * zp[i] + r[L.QR_A0 + i]) - b * zp[i]
                      - cp[_L2P + i] * z2p[i])
            # (static: the 0 of _kappa2 for a funnel that is off, the same operations)
            k2 = 0.0 if static else _kappa2(fs_funnel, kt, ap, cp[_KPD + i], lam,
                                            kbdp, beta)
            nup[i] -= k2 * z2p[i]
        rho_form = int(cp[_RHOF])
        nn = np.sqrt(nup[0] ** 2 + nup[1] ** 2 + nup[2] ** 2)
        rho_p = 0.0
        if cp[_ROB] != 0.0:
            rho_p = rho_p_bound(rho_form, cp[_EP], mbar, g, cp[_DPB], nn)
            # adaptive laws: ρ_p = ρ_printed + K̂_p · (1, ‖ν̄_p‖, ‖ṗ‖²)
            v2 = y[_V] ** 2 + y[_V + 1] ** 2 + y[_V + 2] ** 2
            if static:  # what _adapted_rho adds for a law that does not adapt
                rho_p += 0.0
            else:
                rho_p += _adapted_rho(mem, cp, 0.0, z2p, nn, v2, dt_a)
                _track_range(mem, cp, 0.0, first, rho_p)
        per_axis = cp[_SATF] == 1.0
        s = rho_p * _sat_scale(z2p[0], z2p[1], z2p[2], cp[_EPSP])
        # (a loop rather than three unrolled lines: Numba's compile time grows with the number of
        # operations written out, and each element is the same expression)
        f = carray(stack_f64(3), (3,))
        for i in range(3):
            si = rho_p * _axis_scale(z2p[i], cp[_EPSP]) if per_axis else s
            v = nup[i] - si * z2p[i]
            if i == 2:
                v += g
            f[i] = mbar * v
        desired_attitude(f[0], f[1], f[2], r[L.QR_YAW], Rd)
        u[0] = f[0] * R[0, 2] + f[1] * R[1, 2] + f[2] * R[2, 2]

        # ---- desired attitude rates: command filter on (φ_d, θ_d), analytic yaw ------------
        eul_d = carray(stack_f64(3), (3,))
        rot_to_euler(Rd, eul_d)
        qd_dot = carray(stack_f64(3), (3,))
        qd_ddot = carray(stack_f64(3), (3,))
        wf, zf = cp[_FW], cp[_FZ]
        if mem[_M_INIT] == 0.0:  # start at rest on the first command
            mem[_M_INIT] = 1.0
            mem[_M_F], mem[_M_F + 1] = eul_d[0], 0.0
            mem[_M_F + 2], mem[_M_F + 3] = eul_d[1], 0.0
            mem[_M_U], mem[_M_U + 1] = eul_d[0], eul_d[1]
            mem[_M_T] = t
        dt = t - mem[_M_T]
        mem[_M_T] = t
        if dt > 0.0:  # advance over the last interval, driven by the input held since then (ZOH)
            _advance_filter(mem, wf, zf, dt)
        for j in range(2):
            x1, x2 = mem[_M_F + 2 * j], mem[_M_F + 2 * j + 1]
            mem[_M_U + j] = eul_d[j]  # held until the next step
            qd_dot[j] = x2
            qd_ddot[j] = wf * wf * (eul_d[j] - x1) - 2.0 * zf * wf * x2
        qd_dot[2] = r[L.QR_YAW_RATE]
        qd_ddot[2] = r[L.QR_YAW_ACC]
        consistent = cp[_INNER] == 1.0
        _filtered_desired(consistent, mem, r[L.QR_YAW], eul_d, Rd)

        # ---- inner loop --------------------------------------------------------------------
        zq = carray(stack_f64(3), (3,))
        c_err = cp[_HALF]
        attitude_error_scaled(Rd, R, c_err, zq)
        Wd = carray(stack_f64(9), (3, 3))
        euler_rate_matrix(eul_d[0], eul_d[1], Wd)
        # ω_d = W(q_d) q̇_d in the desired frame (once, not once per axis); e_Ω = ω − RᵀR_d ω_d
        wd0 = Wd[0, 0] * qd_dot[0] + Wd[0, 1] * qd_dot[1] + Wd[0, 2] * qd_dot[2]
        wd1 = Wd[1, 0] * qd_dot[0] + Wd[1, 1] * qd_dot[1] + Wd[1, 2] * qd_dot[2]
        wd2 = Wd[2, 0] * qd_dot[0] + Wd[2, 1] * qd_dot[1] + Wd[2, 2] * qd_dot[2]
        e_om = carray(stack_f64(3), (3,))
        for a in range(3):
            s_a = 0.0
            for k in range(3):
                s_a += R[k, a] * (Rd[k, 0] * wd0 + Rd[k, 1] * wd1 + Rd[k, 2] * wd2)
            e_om[a] = w[a] - s_a
        zq_dot = carray(stack_f64(3), (3,))
        attitude_error_rate_scaled(Rd, R, e_om, c_err, zq_dot)
        z2q = carray(stack_f64(3), (3,))
        nuq = carray(stack_f64(3), (3,))
        for i in range(3):
            lam = cp[_L1Q + i] + kbq
            z2q[i] = _inner_z2(consistent, zq[i], zq_dot[i], lam, qdot[i], qd_dot[i])
            kt = cp[_KQ + i] * sgq
            b = barrier_gain(mode, zq[i], z2q[i], kt, cp[_KQD + i], lam)
            nuq[i] = ((-lam * zq_dot[i] - kbdq * zq[i] + qd_ddot[i]) - b * zq[i]
                      - cp[_L2Q + i] * z2q[i])
            # (static: the 0 of _kappa2 for a funnel that is off, the same operations)
            k2 = 0.0 if static else _kappa2(fs_funnel, kt, aq, cp[_KQD + i], lam,
                                            kbdq, beta)
            nuq[i] -= k2 * z2q[i]
        J = carray(stack_f64(9), (3, 3))
        C = carray(stack_f64(9), (3, 3))
        attitude_el_model_sc(sf, cf, st, ct, qdot, cp[_JBAR:_JBAR + 3], J, C)
        rho_q = 0.0
        if cp[_ROB] != 0.0:
            nq = np.sqrt(nuq[0] ** 2 + nuq[1] ** 2 + nuq[2] ** 2)
            fac = carray(stack_f64(2), (2,))
            fac[:] = 0.0
            if rho_form == RHO_THESIS:
                rho_q_factors_weighted(cp[_EQ], cp[_DI:_DI + 3], J, sf, cf, st, ct, qdot, fac)
            qn = np.sqrt(qdot[0] ** 2 + qdot[1] ** 2 + qdot[2] ** 2)
            rho_q = rho_q_bound(rho_form, cp[_EQ], cp[_DQB], nq, qn, fac[0], fac[1])
            # adaptive laws: ρ_q = ρ_printed + K̂_q · (1, ‖ν̄_q‖, ‖q̇‖²)
            if static:  # what _adapted_rho adds for a law that does not adapt
                rho_q += 0.0
            else:
                rho_q += _adapted_rho(mem, cp, 1.0, z2q, nq, qn * qn, dt_a)
                _track_range(mem, cp, 1.0, first, rho_q)
        s = rho_q * _sat_scale(z2q[0], z2q[1], z2q[2], cp[_EPSQ])
        nu = carray(stack_f64(3), (3,))
        for i in range(3):
            si = rho_q * _axis_scale(z2q[i], cp[_EPSQ]) if per_axis else s
            nu[i] = nuq[i] - si * z2q[i]
        tq = carray(stack_f64(3), (3,))
        for a in range(3):
            tq[a] = (J[a, 0] * nu[0] + J[a, 1] * nu[1] + J[a, 2] * nu[2]
                     + C[a, 0] * qdot[0] + C[a, 1] * qdot[1] + C[a, 2] * qdot[2])
        # τ_body = W⁻ᵀ τ_q
        W = carray(stack_f64(9), (3, 3))
        Winv = carray(stack_f64(9), (3, 3))
        euler_rate_matrix_sc(sf, cf, st, ct, W)
        inv3(W, Winv)
        for a in range(3):
            u[L.QU_M0 + a] = Winv[0, a] * tq[0] + Winv[1, a] * tq[1] + Winv[2, a] * tq[2]
        for i in range(3):
            e[_E_P + i] = zp[i]
            e[_E_Q + i] = zq[i]
        if e.shape[0] >= _NE_FULL:  # the full-state law's barriered auxiliary errors z_2p, z_2q
            for i in range(3):
                e[_E_Z2P + i] = z2p[i]
                e[_E_Z2Q + i] = z2q[i]

    # named as the module names it (what the progress lines and the compile profile show)
    body.__name__ = body.__qualname__ = "static_robust_body" if static else "robust_body"
    return njit(cache=True)(body)


#: :func:`robust_step` on the arrays it is given as they are (the funnel and adaptive laws fly
#: it; the engine hands them borrowed); ``static_robust_body`` is :func:`static_robust_step`'s,
#: which the static laws fly
robust_body = _robust_body_of(False)
static_robust_body = _robust_body_of(True)


@njit(cache=True)
def robust_step(t, y, r, cp, mem, u, e):
    """RSB / SMC / full-state BLF step (engine controller signature; see module docstring).

    ``cp`` must hold at least ``ROBUST_PARAMS.n`` and ``mem`` ``ROBUST_MEMORY.n`` numbers
    (``ValueError`` otherwise: compiled code does not check its indices, and a short memory
    would be written past its end)."""
    # the body takes its arrays borrowed: no atomic reference counts in it (sim.scratch.borrowed)
    robust_body(t, borrowed(y), borrowed(r), borrowed(cp), borrowed(mem), borrowed(u),
                borrowed(e))


@njit(cache=True)
def static_robust_step(t, y, r, cp, mem, u, e):
    """:func:`robust_step` for a law with fixed bounds and a fixed switching gain (no funnel,
    no adaptation: ``cp``'s ``funnel`` and ``adapt`` flags 0, else ``ValueError``), the same
    numbers, in a smaller compile (:data:`static_robust_body`, what the static laws fly)."""
    static_robust_body(t, borrowed(y), borrowed(r), borrowed(cp), borrowed(mem), borrowed(u),
                       borrowed(e))


#: The error bounds' names before 0.2.0 (the thesis's symbols), kept only to say what they became.
RENAMED_BOUNDS = {"k_p": "position_bound", "k_q": "attitude_bound",
                  "k_p_rate": "velocity_bound", "k_q_rate": "attitude_rate_bound"}


def renamed_hint(names) -> str:
    """``" (k_p is now position_bound)"`` for the old bound names among ``names``, else ``""``."""
    old = [f"{n} is now {RENAMED_BOUNDS[n]}" for n in sorted(names) if n in RENAMED_BOUNDS]
    return f" ({'; '.join(old)})" if old else ""


@dataclass(frozen=True)
class RobustGains:
    """Gains, bounds and nominal values of the robust laws (SI units, rad).

    The error bounds (the thesis's symbols in brackets): ``position_bound`` (``k_p``, m),
    ``attitude_bound`` (``k_q``, rad, of ``z_q``), and, used by the full-state law only,
    ``velocity_bound`` (``k̇_p``, m/s) and ``attitude_rate_bound`` (``k̇_q``, rad/s).  Gains
    ``Λ`` 1/s, ``m̄`` kg, ``J̄`` kg·m², ``ε_p`` m/s, ``ε_q`` rad/s.  These are *bounds*, not the
    proportional gains other libraries call ``kp``.

    The defaults are values that **fly**: the thesis's chapter-3 gains and
    bounds with the nominal model the thesis's Assumption-2 remark gives for the RotorS Pelican
    over the chapter-3 payload range (``m̄ = 1.345`` kg, ``J̄`` likewise) and ``ε_p = 0.5`` m/s
    (the printed 0.1 destabilises the outer loop: ``docs/chapter3_findings.md``; 0.5 was read off
    flights before the design rule existed, i.e. tuned).  The gains a stated rule chooses for a
    vehicle and its rates before flight come from :func:`blfquad.controllers.design.design`
    (``DesignResult.robust_gains``; ``blfquad design MISSION``).  The thesis's printed values are
    :meth:`thesis_chapter3` (and :meth:`chapter4`).

    ``disturbance_p`` and ``disturbance_q`` are the norms of the printed "disturbance bounds for
    the outer-loop controller" ``[0, 0, 0.5]`` and "for the inner-loop controller"
    ``[0.01, 0.01, 0.02]``.  What they bound depends on ``rho_form``:

    * ``"thesis"`` (default): the external disturbances of the model, ``‖d_p‖ ≤ disturbance_p``
      (N) and ``‖d_q‖ ≤ disturbance_q`` (N·m), and ``ρ_p``, ``ρ_q`` follow eqs. (rho_p_chap_3)
      and (rho_q_chap_3) term by term (see :func:`rho_p_bound`, :func:`rho_q_factors`,
      :func:`rho_q_bound`).  Chapter 4 states this reading explicitly ("the upper-bounds of
      ‖d_p‖ and ‖d_q‖ as 1.73 and 0.173").
    * ``"lumped"``: the bounds of the whole non-``ν`` terms, ``m⁻¹(‖ḡ − g‖ + ‖d_p‖)`` (m/s²)
      and ``‖J⁻¹(d_q + ΔC q̇)‖`` (rad/s²) — drops the gravity mismatch ``E_p g``; kept for
      sensitivity studies.

    ``attitude_error_half`` (default ``True``) chooses Mellinger's ``z_q = ½(R_dᵀR − RᵀR_d)^∨``
    (``z_q ≈`` the rotation angle, the only form the thesis's own tables fit:
    ``docs/robust_law.md``, "Which attitude error, and why"), or, with ``False``,
    ``(R_dᵀR − RᵀR_d)^∨`` as the thesis prints it (about twice the angle;
    :meth:`thesis_chapter3` and :meth:`chapter4` fly it); :attr:`attitude_error_form` names the
    one flown.
    """

    position_bound: tuple = (0.3, 0.3, 0.16)
    attitude_bound: tuple = (0.5, 0.5, 0.25)
    velocity_bound: tuple = (0.55, 0.55, 0.7)
    attitude_rate_bound: tuple = (0.43, 0.43, 0.174)
    lambda1_p: tuple = (0.1, 0.1, 0.1)
    lambda2_p: tuple = (6.0, 6.0, 6.0)
    lambda1_q: tuple = (24.0, 24.0, 8.0)
    lambda2_q: tuple = (15.0, 15.0, 15.0)
    mass: float = 1.345
    inertia: tuple = (0.01364, 0.01361, 0.02308)
    E_p: float = 0.3
    E_q: float = 0.3
    eps_p: float = 0.5
    eps_q: float = 1.0
    disturbance_p: float = 0.5
    disturbance_q: float = float(np.linalg.norm([0.01, 0.01, 0.02]))
    filter_frequency: float = 50.0  # rad/s, command filter of (φ_d, θ_d), exact ZOH discretisation
    filter_damping: float = 1.0
    rho_form: str = "thesis"  # "thesis" | "lumped": what disturbance_p/_q bound (see above)
    attitude_error_half: bool = True  # True: z_q = ½(R_dᵀR − RᵀR_d)^∨ (Mellinger); False: printed
    saturation: str = "vector"  # "vector": ρ sat(z_2, ε) (thesis); "axis": ρ sat(z_2,i/ε) per axis
    # "printed": z_q against the unfiltered R_d, z_2q = q̇ − α_q (Euler rates; thesis);
    # "consistent": z_q against R(φ_f, θ_f, ψ_d), z_2q = ż_q + Λ1q z_q (docs/robust_law.md)
    inner_loop: str = "printed"
    # adaptive switching gain, read only by the adaptive laws (rsb-adaptive, fsblf-adaptive;
    # docs/adaptive.md): ρ = ρ_printed + K̂·φ, dK̂_i/dt = γ_i ‖z_2‖ φ_i [‖z_2‖ ≥ ε] − σ K̂_i
    adapt_rate_p: tuple = (20.0, 0.0, 0.0)  # γ_p for φ = (1, ‖ν̄_p‖, ‖ṗ‖²): 1/s², s²/m², s²/m⁴
    adapt_rate_q: tuple = (20.0, 0.0, 0.0)  # γ_q for φ = (1, ‖ν̄_q‖, ‖q̇‖²): 1/s², s²/rad², s²/rad⁴
    adapt_leak_p: float = 0.2  # σ_p, 1/s: the outer K̂ forget with time constant 1/σ_p
    adapt_leak_q: float = 0.2  # σ_q, 1/s
    funnel_beta: float = 0.0  # β of κ̄ = √((k̇/k)² + β), 1/s² (funnel laws only; docs/funnel.md)

    def __post_init__(self):
        for f in ("position_bound", "attitude_bound", "velocity_bound", "attitude_rate_bound",
                  "lambda1_p", "lambda2_p", "lambda1_q", "lambda2_q", "inertia"):
            object.__setattr__(self, f, tuple(three_numbers(getattr(self, f), f"RobustGains.{f}")))
        for f in ("mass", "eps_p", "eps_q", "filter_frequency", "filter_damping"):
            v = getattr(self, f)
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"RobustGains.{f} must be > 0, got {v!r}")
        for f in ("E_p", "E_q"):
            v = getattr(self, f)
            if not (0.0 <= v < 1.0):
                raise ValueError(f"RobustGains.{f} must satisfy 0 <= {f} < 1 (Assumption 2), "
                                 f"got {v!r}")
        for f in ("disturbance_p", "disturbance_q", "funnel_beta"):
            v = getattr(self, f)
            if not np.isfinite(v) or v < 0:
                raise ValueError(f"RobustGains.{f} must be >= 0, got {v!r}")
        if not isinstance(self.attitude_error_half, (bool, np.bool_)):
            raise ValueError(f"RobustGains.attitude_error_half must be true or false, got "
                             f"{self.attitude_error_half!r}")
        object.__setattr__(self, "attitude_error_half", bool(self.attitude_error_half))
        if self.saturation not in SATURATION_FORMS:
            raise ValueError(f"RobustGains.saturation must be one of {SATURATION_FORMS}, got "
                             f"{self.saturation!r}")
        if self.inner_loop not in INNER_LOOP_FORMS:
            raise ValueError(f"RobustGains.inner_loop must be one of {INNER_LOOP_FORMS}, got "
                             f"{self.inner_loop!r}")
        for loop in ("p", "q"):
            rate, leak = f"adapt_rate_{loop}", f"adapt_leak_{loop}"
            a = three_numbers(getattr(self, rate), f"RobustGains.{rate}", zero_ok=True)
            object.__setattr__(self, rate, tuple(float(v) for v in a))
            sigma = getattr(self, leak)
            if not np.isfinite(sigma) or sigma < 0:
                raise ValueError(f"RobustGains.{leak} must be >= 0, got {sigma!r}")
            if sigma == 0 and np.any(a > 0):
                raise ValueError(f"RobustGains.{leak} must be > 0 when {rate} is not zero "
                                 f"(without leakage the adapted gain has no bound), got {sigma!r}")
        if self.rho_form not in RHO_FORMS:
            raise ValueError(f"RobustGains.rho_form must be one of {RHO_FORMS}, got "
                             f"{self.rho_form!r}")

    @classmethod
    def thesis_chapter3(cls) -> RobustGains:
        """The thesis's chapter-3 values as printed (section "Simulation Verification"):
        ``m̄ = 2`` kg, ``J̄ = diag(0.02, 0.02, 0.04)``, ``ε_p = 0.1``, and the attitude error
        as eq. (z_q_chap_3) prints it, ``z_q = (R_dᵀR − RᵀR_d)^∨`` without ½
        (``attitude_error_half=False``, explicitly: the default is the ½ form); the other
        defaults."""
        return cls(mass=2.0, inertia=(0.02, 0.02, 0.04), eps_p=0.1, attitude_error_half=False)

    @classmethod
    def chapter4(cls) -> RobustGains:
        """The thesis's chapter-4 experiment: 1.5 kg nominal, tray-sized bounds.

        ``k_p = 0.2`` m, ``k̇_p = (0.55, 0.55, 0.7)`` m/s, ``k_q = 0.174`` rad,
        ``k̇_q = (0.43, 0.43, 0.174)`` rad/s, ``Λ1p = 0.5``, ``Λ2p = 10``, ``Λ1q = (20, 20, 12)``,
        ``Λ2q = 15``, ``m̄ = 1.5`` kg, ``J̄ = diag(0.02, 0.02, 0.04)``, ``E_p = E_q = 0.3``,
        ``ε_p = 0.1``, ``ε_q = 1``, "the upper-bounds of ‖d_p‖ and ‖d_q‖ as 1.73 and 0.173"
        (N and N·m in the default ``rho_form = "thesis"``), and the attitude error as eq. (z_q)
        prints it, without ½ (``attitude_error_half=False``, explicitly: the default is the ½
        form).
        """
        return cls(position_bound=(0.2, 0.2, 0.2), attitude_bound=(0.174, 0.174, 0.174),
                   velocity_bound=(0.55, 0.55, 0.7), attitude_rate_bound=(0.43, 0.43, 0.174),
                   lambda1_p=(0.5, 0.5, 0.5), lambda2_p=(10.0, 10.0, 10.0),
                   lambda1_q=(20.0, 20.0, 12.0), lambda2_q=(15.0, 15.0, 15.0), mass=1.5,
                   inertia=(0.02, 0.02, 0.04), E_p=0.3, E_q=0.3, eps_p=0.1, eps_q=1.0,
                   disturbance_p=1.73, disturbance_q=0.173, attitude_error_half=False)

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    @property
    def attitude_error_form(self) -> str:
        """Which attitude error the law flies, for tables: ``"thesis (no 1/2)"`` or
        ``"Mellinger (1/2)"``."""
        return "Mellinger (1/2)" if self.attitude_error_half else "thesis (no 1/2)"

    # --- the robust gains as the compiled law computes them (for checks and tables) ---------
    def rho_p(self, nu_bar_norm: float) -> float:
        """``ρ_p`` (m/s²) for ``‖ν̄_p‖ = nu_bar_norm`` (m/s²), per :attr:`rho_form`."""
        return float(rho_p_bound(RHO_FORMS.index(self.rho_form), self.E_p, self.mass, GRAVITY,
                                 self.disturbance_p, float(nu_bar_norm)))

    def rho_q_terms(self, phi: float, theta: float, qdot) -> dict:
        """The model factors of ``ρ_q`` (thesis form) at roll ``phi``, pitch ``theta`` (rad) and
        Euler rates ``qdot`` (rad/s): ``inv_Jbar_norm`` ``‖J̄⁻¹(q)‖``, ``inv_J_bound``
        ``(1 + E_q)‖J̄⁻¹(q)‖`` (1/(kg·m²)) and ``delta_C_bound`` (bound of ``‖ΔC‖``, kg·m²/s)."""
        Jb, Cb = np.empty((3, 3)), np.empty((3, 3))
        qd = np.ascontiguousarray(qdot, float)
        inertia = np.asarray(self.inertia, float)
        attitude_el_model(float(phi), float(theta), qd, inertia, Jb, Cb)
        out = np.zeros(2)
        rho_q_factors(self.E_q, Jb, float(phi), float(theta), qd, inertia, out)
        return dict(inv_Jbar_norm=float(out[0] / (1.0 + self.E_q)), inv_J_bound=float(out[0]),
                    delta_C_bound=float(out[1]))

    def rho_q(self, nu_bar_norm: float, phi: float, theta: float, qdot) -> float:
        """``ρ_q`` (rad/s²) for ``‖ν̄_q‖ = nu_bar_norm`` at ``(φ, θ, q̇)``, per :attr:`rho_form`."""
        t = self.rho_q_terms(phi, theta, qdot)
        return float(rho_q_bound(RHO_FORMS.index(self.rho_form), self.E_q, self.disturbance_q,
                                 float(nu_bar_norm), float(np.linalg.norm(qdot)),
                                 t["inv_J_bound"], t["delta_C_bound"]))

    def pack(self, mode: int, robust: bool = True, adaptive: bool = False,
             position_schedule: BoundSchedule | None = None,
             attitude_schedule: BoundSchedule | None = None) -> np.ndarray:
        """The parameter vector ``cp`` of :func:`robust_step`, shape (``_NP``,), for law
        ``mode``, with (``robust``) or without the robust input, and with the switching gain
        adapted online (``adaptive``, docs/adaptive.md) or as printed.

        With a schedule (either), the funnel block is on: bounds ``k σ(t)`` and the terms of
        ``docs/funnel.md``; the other schedule defaults to :class:`ConstantSchedule`."""
        cp = np.zeros(_NP)
        cp[_MODE] = mode
        cp[_KP:_KP + 3] = self.position_bound
        cp[_KQ:_KQ + 3] = self.attitude_bound
        cp[_KPD:_KPD + 3] = self.velocity_bound
        cp[_KQD:_KQD + 3] = self.attitude_rate_bound
        cp[_L1P:_L1P + 3] = self.lambda1_p
        cp[_L2P:_L2P + 3] = self.lambda2_p
        cp[_L1Q:_L1Q + 3] = self.lambda1_q
        cp[_L2Q:_L2Q + 3] = self.lambda2_q
        cp[_MBAR] = self.mass
        cp[_JBAR:_JBAR + 3] = self.inertia
        cp[_G] = GRAVITY
        cp[_EP], cp[_EQ] = self.E_p, self.E_q
        cp[_EPSP], cp[_EPSQ] = self.eps_p, self.eps_q
        cp[_DPB], cp[_DQB] = self.disturbance_p, self.disturbance_q
        cp[_FW], cp[_FZ] = self.filter_frequency, self.filter_damping
        cp[_RHOF] = RHO_FORMS.index(self.rho_form)
        cp[_ROB] = 1.0 if robust else 0.0
        cp[_HALF] = 0.5 if self.attitude_error_half else 1.0
        cp[_SATF] = SATURATION_FORMS.index(self.saturation)
        cp[_INNER] = INNER_LOOP_FORMS.index(self.inner_loop)
        cp[_ADAPT] = 1.0 if adaptive else 0.0
        cp[_GAP:_GAP + 3], cp[_SGP] = self.adapt_rate_p, self.adapt_leak_p
        cp[_GAQ:_GAQ + 3], cp[_SGQ] = self.adapt_rate_q, self.adapt_leak_q
        if position_schedule is not None or attitude_schedule is not None:
            cp[_FUN] = 1.0
            cp[_FBETA] = self.funnel_beta
            cp[_FSCHP:_FSCHP + SCHEDULE_SIZE] = (position_schedule or ConstantSchedule()).pack()
            cp[_FSCHQ:_FSCHQ + SCHEDULE_SIZE] = (attitude_schedule or ConstantSchedule()).pack()
        # derived, per flight: the same function's Python body (the same IEEE operations, so
        # the same numbers), which spares a first flight its compile on the critical path
        delta_inertia.py_func(cp[_EQ], cp[_JBAR:_JBAR + 3], cp[_DI:_DI + 3])
        return cp


_TV, _TM = types.float64[::1], types.float64[:, ::1]  # argument types of the helpers
_TF, _TI, _TB = types.float64, types.int64, types.boolean
#: The helpers :func:`robust_body` calls, in the order it first calls them, with the types it
#: calls them with (``Controller.step_helpers``): about half of the step's first compile, which
#: a first flight shares between two processes (``tests/test_robust.py`` checks the types).
STEP_HELPERS = (
    (schedule_eval, (_TV, _TI, _TF, _TV)),
    (rho_p_bound, (_TI, _TF, _TF, _TF, _TF, _TF)),
    (_adapted_rho, (_TV, _TV, _TF, _TV, _TF, _TF, _TF)),
    (_track_range, (_TV, _TV, _TF, _TB, _TF)),
    (desired_attitude, (_TF, _TF, _TF, _TF, _TM)),
    (command_filter_transition, (_TF, _TF, _TF, _TM)),
    (attitude_error_scaled, (_TM, _TM, _TF, _TV)),
    (attitude_error_rate_scaled, (_TM, _TM, _TV, _TF, _TV)),
    (attitude_el_model_sc, (_TF, _TF, _TF, _TF, _TV, _TV, _TM, _TM)),
    (rho_q_factors_weighted, (_TF, _TV, _TM, _TF, _TF, _TF, _TF, _TV, _TV)),
    (rho_q_bound, (_TI, _TF, _TF, _TF, _TF, _TF, _TF)),
)
#: Those :data:`static_robust_body` calls (not the funnel's and the adaptive gain's).
STATIC_STEP_HELPERS = tuple(h for h in STEP_HELPERS
                            if h[0] not in (schedule_eval, _adapted_rho, _track_range))


class _RobustLaw(Controller):
    plant_kind = "quadrotor"
    command_level = "wrench"
    n_command = L.QU_N
    n_error = L.QE_N
    error_names: tuple[str, ...] = L.QE_NAMES
    mode: int
    robust: bool = True  # False: the robust input Δν is left out (ρ_p = ρ_q = 0)
    adaptive: bool = False  # True: the switching gain is adapted online (docs/adaptive.md)

    def __init__(self, gains: RobustGains | None = None, **overrides):
        super().__init__()
        self.step_helpers = STATIC_STEP_HELPERS if self.static else STEP_HELPERS
        base = gains if gains is not None else RobustGains()
        unknown = set(overrides) - set(RobustGains.field_names())
        if unknown:
            raise TypeError(f"unknown {type(self).__name__} gains: {sorted(unknown)}"
                            + renamed_hint(unknown))
        self.gains = RobustGains(**{**base.__dict__, **overrides}) if overrides else base

    @classmethod
    def for_mission(cls, mission: MissionLike, gains) -> _RobustLaw:
        """From the thesis's printed gains of the mission's chapter (:meth:`RobustGains.chapter4`
        for the tray, :meth:`RobustGains.thesis_chapter3` otherwise) with the mission's bounds
        (``position_bound``, ``attitude_bound``, and the velocity and rate bounds where the
        mission states them) and nominal model, then ``gains``; a wrapper's own keywords come
        from :meth:`_mission_options`."""
        gains = dict(gains)
        own = cls._mission_options(mission, gains)
        base = RobustGains.chapter4() if mission.kind == "tray" else RobustGains.thesis_chapter3()
        b = mission.spec.bounds
        kw = dict(position_bound=tuple(b.position), attitude_bound=tuple(b.attitude),
                  mass=mission.nominal.mass, inertia=tuple(mission.nominal.inertia))
        if mission.rate_bounds is not None:
            kw.update(velocity_bound=tuple(b.velocity), attitude_rate_bound=tuple(b.attitude_rate))
        return cls(RobustGains(**{**base.__dict__, **kw, **gains}), **own)

    @classmethod
    def _mission_options(cls, mission: MissionLike, gains: dict) -> dict:
        """The keywords besides the gains a wrapper of the law takes on ``mission``, taken out of
        ``gains`` (the law itself: none)."""
        return {}

    def nominal_model(self) -> dict:
        return nominal_values(self.gains.mass, self.gains.inertia)

    @property
    def static(self) -> bool:
        """Fixed bounds and a fixed switching gain (no funnel, no adaptation): the law flies
        :data:`static_robust_body`, the same numbers as :data:`robust_body` in a smaller
        compile."""
        return not self.adaptive and not self.time_varying_bounds

    @property
    def step_fn(self):
        """The body itself (:data:`static_robust_body` or :data:`robust_body`, by
        :attr:`static`; it checks ``cp`` and ``mem`` as :func:`robust_step` does), without the
        wrapper that hands a direct caller's arrays to it borrowed: the engine hands its roles
        borrowed arrays already, and a first flight is spared the wrapper's compile, which links
        and optimises the body's code once more (issue #29)."""
        return static_robust_body if self.static else robust_body

    @property
    def attitude_error_form(self) -> str:
        """``"thesis (no 1/2)"`` or ``"Mellinger (1/2)"``: the ``z_q`` this law flies and
        reports."""
        return self.gains.attitude_error_form

    def params(self) -> np.ndarray:
        return self.gains.pack(self.mode, robust=self.robust, adaptive=self.adaptive)

    def initial_memory(self) -> np.ndarray:
        return np.zeros(_NMEM)

    def command_filter_state(self) -> np.ndarray:
        """The command filter after the last :meth:`update`: ``(φ_f, φ̇_f, θ_f, θ̇_f)`` (rad, rad/s),
        the filtered desired roll and pitch and the rates the law uses as ``q̇_d``."""
        if self._mem is None:
            raise RuntimeError("no update() yet: the filter starts at the first command")
        return self._mem[_M_F:_M_F + 4].copy()

    def adaptation(self, memory=None) -> dict | None:
        """The adapted switching gains, read from a controller memory: ``None`` for a law that
        does not adapt.

        Parameters
        ----------
        memory : ndarray, shape (29,), optional
            A flight's final memory (``SimResult.controller_memory``); default the memory of
            the last :meth:`update`.

        Returns
        -------
        dict
            ``K_p``, ``K_q``: the coefficients ``K̂`` at the end (3 each, for
            ``φ = (1, ‖ν̄‖, ‖ẋ‖²)``), ``K_p_max``, ``K_q_max``: the largest each reached,
            ``rho_p_range`` (m/s²), ``rho_q_range`` (rad/s²): the smallest and largest
            switching gain ``ρ = ρ_printed + K̂·φ`` flown.
        """
        if not self.adaptive:
            return None
        mem = self._mem if memory is None else np.asarray(memory, float)
        if mem is None:
            raise RuntimeError("no update() yet and no memory given: nothing has adapted")
        if mem.shape != (_NMEM,):
            raise ValueError(f"{type(self).__name__}.adaptation: memory must have shape "
                             f"({_NMEM},), got {mem.shape}")
        return dict(K_p=mem[_M_KP:_M_KP + 3].copy(), K_q=mem[_M_KQ:_M_KQ + 3].copy(),
                    K_p_max=mem[_M_KMAX:_M_KMAX + 3].copy(),
                    K_q_max=mem[_M_KMAX + 3:_M_KMAX + 6].copy(),
                    rho_p_range=(float(mem[_M_RHO]), float(mem[_M_RHO + 1])),
                    rho_q_range=(float(mem[_M_RHO + 2]), float(mem[_M_RHO + 3])))


#: The shared base of the robust laws (RSB, SMC, full-state BLF and their variants).
RobustLaw = _RobustLaw


class RSBController(_RobustLaw):
    """Robust symmetric BLF position + attitude controller (thesis ch. 3, "RSB").

    Keeps ``|z_p,i| < k_p,i`` and ``|z_q,i| < k_q,i`` under Assumptions 1–3; the law is undefined
    outside the bounds, so a run stops at a violation.  See the module docstring for the
    equations and the choices made where the thesis is silent.

    Parameters
    ----------
    gains : RobustGains, optional
        Default: ``RobustGains()``, the thesis's chapter-3 gains with the values that fly
        (``m̄ = 1.345`` kg, ``ε_p = 0.5`` m/s, the ½ attitude error);
        :meth:`RobustGains.thesis_chapter3` for the printed ones.
    **overrides
        Any :class:`RobustGains` field, e.g. ``RSBController(mass=1.5)``.
    """

    name = "rsb"
    mode = MODE_RSB
    stop_on_violation = True

    def error_bounds(self):
        k = np.r_[self.gains.position_bound, self.gains.attitude_bound]
        return -k, k.copy()


class SMCController(_RobustLaw):
    """Sliding-mode baseline with the RSB's surfaces, nominal model and switching gain.

    ``s_p = ż_p + Λ1p z_p`` and ``s_q = q̇ − q̇_d + Λ1q z_q`` (the RSB's ``z_2``); equivalent
    control on the nominal model, a proportional reaching term ``−Λ2 s`` and the switching term
    ``−ρ sat(s, ε)`` with ``ρ`` from the same bounds — :func:`robust_step` without the barrier
    term.  Note that with the thesis's ``Λ1p = 0.1`` the position sliding surface has a 10 s
    time constant; that is the thesis's choice for parity, not a handicap added here.
    """

    name = "smc"
    mode = MODE_SMC


FULL_STATE_ERROR_NAMES = ("x", "y", "z", "phi", "theta", "psi",
                          "z2_x", "z2_y", "z2_z", "z2_phi", "z2_theta", "z2_psi")


class FullStateBLFController(_RobustLaw):
    """Full-state-constrained robust BLF (thesis ch. 4): bounds on position, attitude, linear
    velocity and Euler-rate errors.

    :func:`robust_step` in mode 2: the barrier term is ``D_3 z = D_2⁻¹ D z`` with
    ``D_2 = diag(1/(k_2² − z_2²))`` and ``k_2 = k̇ + Λ1 k``, which keeps ``|z_2| < k_2``; with
    ``|z| < k`` that is what ``|ż| < k̇`` needs (``|z_2| ≤ |ż| + Λ1 |z|``).  It reports the
    twelve errors its barriers act on — ``z_p``, ``z_q``, ``z_2p``, ``z_2q`` — against
    ``(k_p, k_q, k_2p, k_2q)``; outside them the law is undefined, so a run stops there, and a
    start outside them is refused before flight with the numbers.

    Note (a gap in the thesis's argument): the barrier keeps ``|z_2| < k_2``, which bounds the
    rate error only by ``|ż| ≤ |z_2| + Λ1 |z| < k̇ + 2 Λ1 k``, not by ``k̇``: the implication
    runs from the rate bound to ``z_2``, not back.  The velocity and Euler-rate bounds ``k̇``
    are therefore *claims to check* (see :mod:`blfquad.analysis.missions`), not constraints
    this law enforces.

    Defaults are the thesis's chapter-4 experiment (see :meth:`RobustGains.chapter4`).
    """

    name = "fsblf"
    mode = MODE_FULL_STATE
    n_error = _NE_FULL
    error_names = FULL_STATE_ERROR_NAMES
    stop_on_violation = True

    def __init__(self, gains: RobustGains | None = None, **overrides):
        super().__init__(gains if gains is not None else RobustGains.chapter4(), **overrides)

    def error_bounds(self):
        g = self.gains
        a = np.asarray
        k2p = a(g.velocity_bound) + a(g.lambda1_p) * a(g.position_bound)
        k2q = a(g.attitude_rate_bound) + a(g.lambda1_q) * a(g.attitude_bound)
        k = np.r_[g.position_bound, g.attitude_bound, k2p, k2q]
        return -k, k.copy()


class BLFNominalController(RSBController):
    """The chapter-3 BLF law without its robust input (issue #18): ``Δν_p = Δν_q = 0``.

    Same surfaces ``z_2``, barriers ``D``, nominal model ``(m̄, J̄, C̄)``, command filter and
    attitude error as :class:`RSBController`; only ``ρ_p = ρ_q = 0``, so ``E_p``, ``E_q``,
    ``ε``, ``disturbance_*`` and ``rho_form`` have no effect.  This is the standard
    (non-robust) BLF the thesis's chapter-4 footnote declines to fly; it isolates what the
    robust term adds.  The theorem does not cover it under uncertainty: with the exact model it
    keeps the bounds (tested), with model error it may not.
    """

    name = "blf-nominal"
    robust = False


class FullStateBLFNominalController(FullStateBLFController):
    """The chapter-4 full-state BLF law without its robust input (issue #18): ``ρ = 0``.

    Same barriers ``D_3 = D_2⁻¹ D``, surfaces and nominal model as
    :class:`FullStateBLFController` (defaults: the chapter-4 gains); twelve guarded errors.
    """

    name = "fsblf-nominal"
    robust = False


class RSBAdaptiveController(RSBController):
    """The chapter-3 RSB with its switching gain adapted online (issue #16 part 3).

    The same compiled :func:`robust_step` with ``cp[_ADAPT] = 1``: ``ρ_p`` and ``ρ_q`` become
    ``ρ_printed + K̂·φ`` with ``φ = (1, ‖ν̄‖, ‖ẋ‖²)`` and ``K̂`` adapted from ``‖z_2‖`` outside
    the boundary layer, with leakage (:func:`adapt_gain`; gains ``adapt_rate_*``,
    ``adapt_leak_*`` of :class:`RobustGains`).  The barrier term is unchanged.  With every
    rate zero it is :class:`RSBController`; with the printed bounds set to zero
    (``E_p = E_q = disturbance_p = disturbance_q = 0``) the whole switching gain is adapted.
    :meth:`adaptation` reads the adapted gains; ``docs/adaptive.md`` states the law, what its
    Lyapunov argument proves and what it does not, and measures it on pipe and ring.
    """

    name = "rsb-adaptive"
    adaptive = True


class FullStateBLFAdaptiveController(FullStateBLFController):
    """The chapter-4 full-state BLF with its switching gain adapted online: as
    :class:`RSBAdaptiveController`, on :class:`FullStateBLFController` (twelve guarded
    errors, the chapter-4 defaults)."""

    name = "fsblf-adaptive"
    adaptive = True


class _FunnelLaw:
    """Mixin of the funnel laws (issue #16, ``docs/funnel.md``): the robust law with
    time-varying bounds ``k σ_p(t)`` on the position errors and ``k σ_q(t)`` on the attitude
    errors, and the extra gain ``κ̄ = √((k̇/k)² + β)`` (``β`` = ``RobustGains.funnel_beta``) in
    the virtual control, with its rate ``κ̄̇`` in ``α̇``.  The proof needs ``k, k̇, k̈`` bounded
    and ``k ≥ k_min > 0`` (the validated schedules of :mod:`blfquad.references.schedules`)."""

    time_varying_bounds = True
    position_schedule: BoundSchedule
    attitude_schedule: BoundSchedule

    def __init__(self, gains: RobustGains | None = None, position_schedule=None,
                 attitude_schedule=None, **overrides):
        super().__init__(gains, **overrides)  # type: ignore[call-arg]  # a mixin: the law is next
        self._set_schedules(position_schedule, attitude_schedule)

    @classmethod
    def _mission_options(cls, mission: MissionLike, gains: dict) -> dict:
        """The law flies the mission's bound schedules (``[bounds.schedule]``)."""
        own = super()._mission_options(mission, gains)  # type: ignore[misc]
        own.update(mission.schedules())
        return own

    def error_bounds(self):
        """The bounds at ``t = 0`` (the start the law must begin inside)."""
        lo, hi = self.error_bounds_at([0.0])
        return lo[0], hi[0]

    def _set_schedules(self, position_schedule, attitude_schedule):
        for name, sch in (("position_schedule", position_schedule),
                          ("attitude_schedule", attitude_schedule)):
            if sch is not None and not isinstance(sch, BoundSchedule):
                raise ValueError(f"{type(self).__name__}.{name} must be a BoundSchedule "
                                 f"(blfquad.references.schedules), got {sch!r}")
        self.position_schedule = position_schedule or ConstantSchedule()
        self.attitude_schedule = attitude_schedule or ConstantSchedule()

    def params(self) -> np.ndarray:
        return self.gains.pack(self.mode, robust=self.robust,  # type: ignore[attr-defined]
                               adaptive=self.adaptive,  # type: ignore[attr-defined]
                               position_schedule=self.position_schedule,
                               attitude_schedule=self.attitude_schedule)

    def _bounds_table(self, t) -> np.ndarray:
        """``|bound|`` of every reported error at the times ``t``, shape (len(t), n_error)."""
        g = self.gains  # type: ignore[attr-defined]
        ts = np.atleast_1d(np.asarray(t, float))
        sp, sq = self.position_schedule.evaluate(ts), self.attitude_schedule.evaluate(ts)
        kp = sp[:, :1] * np.asarray(g.position_bound)
        kq = sq[:, :1] * np.asarray(g.attitude_bound)
        cols = [kp, kq]
        if self.n_error >= _NE_FULL:  # type: ignore[attr-defined]
            # k_2 = k̇ + (Λ1 + κ̄(t)) k(t): the bound the law's z_2 barrier keeps
            for s, k, kd, l1 in ((sp, kp, g.velocity_bound, g.lambda1_p),
                                 (sq, kq, g.attitude_rate_bound, g.lambda1_q)):
                kb = np.empty((s.shape[0], 2))
                kappa_bar_many(s, g.funnel_beta, kb)
                cols.append(np.asarray(kd) + (np.asarray(l1) + kb[:, :1]) * k)
        return np.hstack(cols)

    def error_bounds_at(self, t) -> tuple[np.ndarray, np.ndarray]:
        k = self._bounds_table(t)
        return -k, k.copy()


class RSBFunnelController(_FunnelLaw, RSBController):
    """:class:`RSBController` with time-varying (funnel) bounds (issue #16, ``docs/funnel.md``).

    Parameters
    ----------
    gains : RobustGains, optional
    position_schedule, attitude_schedule : BoundSchedule, optional
        Factors ``σ(t)`` on ``position_bound`` and ``attitude_bound`` (default constant 1:
        with ``funnel_beta = 0`` the law is then the RSB's exactly).
    **overrides
        Any :class:`RobustGains` field (``funnel_beta`` among them).
    """

    name = "rsb-funnel"


class FullStateBLFFunnelController(_FunnelLaw, FullStateBLFController):
    """:class:`FullStateBLFController` with funnel bounds: ``k(t) = k σ(t)`` on ``z``, and the
    ``z_2`` barrier on ``k_2(t) = k̇ + (Λ1 + κ̄(t)) k(t)`` with its own ``κ̄_2`` (docs/funnel.md).
    Parameters as :class:`RSBFunnelController` (defaults: the chapter-4 gains)."""

    name = "fsblf-funnel"
