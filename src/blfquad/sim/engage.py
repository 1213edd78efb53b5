"""Engage: the controller takes over from the measured state, as a real flight stack does.

At engage (the first control step) the vehicle is where it is, not where the mission's
reference starts.  A law handed the mission's reference at once sees the whole start error as
a step, and the moment and thrust it then demands can exceed what the rotors deliver (a
measured cause of the chapter-3 campaign failures: ``docs/design.md``).  With an engage, the
reference the controller flies is the mission's reference plus an offset that starts at the
measured error and vanishes smoothly after ``T`` seconds::

    r_flown(t) = r(t) + o(t − t_e),   o(τ) = Σ_j δ_j T^j H_j(τ/T)   (0 ≤ τ ≤ T),  o = 0 after

with ``δ_0 = p_meas − p_d(t_e)``, ``δ_1 = v_meas − ṗ_d(t_e)``, ``δ_2 = −p̈_d(t_e)``,
``δ_3 = −p⃛_d(t_e)`` (the flown reference starts at the measured position and velocity with
zero acceleration and jerk: the vehicle hovers at engage), and for yaw ``δ_0`` the measured
yaw error (wrapped to ±π), ``δ_1`` the measured yaw-rate error, ``δ_2 = −ψ̈_d``.  ``H_j`` is
the Hermite basis of degree ``2n + 1`` with ``H_j^{(i)}(0) = δ_ij`` and ``H_j^{(i)}(1) = 0`` for
``i ≤ n``: ``n = 2`` is the quintic blend (C², the reference's acceleration continuous),
``n = 3`` the septic (C³, its jerk continuous too).  The reference's higher derivatives that the
laws read (jerk and snap for position) are the blend's own, exact.

The errors the engine monitors against the bounds, and records, are those against the
**mission's** reference: for the position errors (``e[QE_POS]``) it adds ``o(t)`` back to the
error the law computed, ``p − p_d = (p − r_flown) + o``.  The law's own position error (against
the reference it flies) is checked too: a law undefined outside its bounds that leaves them
ends the run like a violation of the mission's bound.  Attitude errors are the law's own
(against the attitude it commands, whose yaw is the blended one), and so are the full-state
law's ``z_2`` errors.

This module is the one place of the blend: the engine calls :func:`engage_step` (its
``engage`` hook, passed by address in ``ControlArgs.engage_step`` and called only in an engaged
run, so a run without an engage never compiles the blend), which calls
:func:`engage_capture`, :func:`engage_reference` and :func:`engage_error`; :class:`Engage`
packs its parameters and evaluates the offset in Python (for checks and the pre-flight
transient).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import layout as L
from ..rotations import quat_to_rot, rot_to_euler

#: blend shapes by name and the order ``n`` of the derivatives they match
SHAPES = {"quintic": 2, "septic": 3}


def hermite_basis(order: int) -> np.ndarray:
    """Coefficients ``C[j, k]`` of ``H_j(s) = Σ_k C[j, k] s^k`` (``j ≤ order``, degree
    ``2 order + 1``) with ``H_j^{(i)}(0) = δ_ij`` and ``H_j^{(i)}(1) = 0`` for ``i ≤ order``.

    Returns
    -------
    ndarray of shape (order + 1, 2 order + 2)
    """
    deg = 2 * order + 1
    rows = []
    for at in (0.0, 1.0):
        for i in range(order + 1):
            rows.append([math.perm(k, i) * at ** (k - i) if k >= i else 0.0
                         for k in range(deg + 1)])
    A = np.array(rows)
    rhs = np.zeros((deg + 1, order + 1))
    rhs[: order + 1] = np.eye(order + 1)
    return np.linalg.solve(A, rhs).T


@dataclass(frozen=True)
class Engage:
    """How the controller takes over: the blend's time and shape (see the module docstring).

    Parameters
    ----------
    time : float
        Blend time ``T``, s (> 0).
    shape : str
        ``"quintic"`` (C²) or ``"septic"`` (C³).
    """

    time: float = 2.0
    shape: str = "quintic"

    def __post_init__(self):
        if not (np.isfinite(self.time) and self.time > 0):
            raise ValueError(f"engage.time must be > 0 s, got {self.time!r}")
        if self.shape not in SHAPES:
            raise ValueError(f"engage.shape must be one of {sorted(SHAPES)}, got {self.shape!r}")

    @property
    def order(self) -> int:
        """Highest derivative of the offset matched at the start and zeroed at the end."""
        return SHAPES[self.shape]

    def pack(self) -> np.ndarray:
        """The engine's engage vector (layout ``QG_*``), shape (QG_N,)."""
        ep = np.zeros(L.QG_N)
        ep[L.QG_T] = self.time
        ep[L.QG_ORDER] = self.order
        C = hermite_basis(self.order)
        coef = np.zeros((L.QG_ORDERS, L.QG_DEGREE))
        coef[: C.shape[0], : C.shape[1]] = C
        ep[L.QG_COEF0:L.QG_N] = coef.ravel()
        return ep

    def at_engage(self, y, r) -> np.ndarray:
        """The reference the controller flies at engage: the mission's reference ``r`` (QR_N,)
        with the offset of the measurement ``y`` (QY_N,) added, as the engine does at the
        first control step."""
        ep, off = self.pack(), np.zeros(L.QG_OFFSET_N)
        out = np.array(r, float)
        engage_capture(0.0, np.ascontiguousarray(y, float), out, ep, off)
        engage_reference(0.0, ep, off, np.zeros((L.QG_ORDERS, 5)), out)
        return out

    def offset(self, tau, delta) -> np.ndarray:
        """The offset ``o`` and its derivatives at ``tau`` s after engage.

        Parameters
        ----------
        tau : float
            Time since engage, s.
        delta : array_like of shape (order + 1,)
            ``δ_j`` (unit of the channel times s^-j).

        Returns
        -------
        ndarray of shape (5,)
            ``o, ȯ, ö, o⃛, o⁗`` (zeros from ``tau = T`` on).
        """
        basis = np.zeros((L.QG_ORDERS, 5))
        offset_basis(self.pack(), float(tau), basis)
        d = np.zeros(L.QG_ORDERS)
        d[: len(delta)] = delta
        return d @ basis


def engage_of(value) -> Engage | None:
    """``None`` (no engage), an :class:`Engage`, or a mapping of its fields, as an Engage."""
    if value is None or isinstance(value, Engage):
        return value
    return Engage(**dict(value))


@njit(cache=True)
def offset_basis(ep, tau, out):
    """``out[j, d] = d^d/dτ^d (T^j H_j(τ/T))`` for ``j < QG_ORDERS``, ``d ≤ 4`` at ``tau`` s
    after engage (zero from ``T`` on), so the offset's ``d``-th derivative is
    ``Σ_j δ_j out[j, d]``."""
    for j in range(out.shape[0]):
        for d in range(out.shape[1]):
            out[j, d] = 0.0
    T = ep[L.QG_T]
    if tau >= T or tau < 0.0:
        return
    s = tau / T
    n = int(ep[L.QG_ORDER])
    for j in range(n + 1):
        for d in range(out.shape[1]):
            acc = 0.0
            for k in range(d, L.QG_DEGREE):
                c = ep[L.QG_COEF0 + L.QG_DEGREE * j + k]
                if c != 0.0:
                    f = 1.0
                    for m in range(d):
                        f *= k - m
                    acc += c * f * s ** (k - d)
            out[j, d] = acc * T ** (j - d)


@njit(cache=True)
def engage_capture(t, y, r, ep, off):
    """At engage (time ``t``): the offsets ``δ`` of the measurement ``y`` from the mission's
    reference ``r``, into ``off`` (layout ``QG_T_START``, ``QG_DELTA0``)."""
    for i in range(off.shape[0]):
        off[i] = 0.0
    off[L.QG_T_START] = t
    n = int(ep[L.QG_ORDER])
    ch = L.QG_CHANNELS
    for c in range(3):
        off[L.QG_DELTA0 + c] = y[L.QX_P0 + c] - r[L.QR_POS.start + c]
        off[L.QG_DELTA0 + ch + c] = y[L.QX_VEL.start + c] - r[L.QR_VEL.start + c]
        off[L.QG_DELTA0 + 2 * ch + c] = -r[L.QR_ACC.start + c]
        if n >= 3:
            off[L.QG_DELTA0 + 3 * ch + c] = -r[L.QR_JERK.start + c]
    R = np.empty((3, 3))
    eul = np.empty(3)
    quat_to_rot(y[L.QX_QUAT], R)
    rot_to_euler(R, eul)
    dpsi = eul[2] - r[L.QR_YAW]
    dpsi = math.atan2(math.sin(dpsi), math.cos(dpsi))
    w = y[L.QX_OMEGA]
    # ψ̇ = (sin φ ω_y + cos φ ω_z) / cos θ  (ZYX Euler rates from the body rates)
    psi_rate = (math.sin(eul[0]) * w[1] + math.cos(eul[0]) * w[2]) / math.cos(eul[1])
    off[L.QG_DELTA0 + 3] = dpsi
    off[L.QG_DELTA0 + ch + 3] = psi_rate - r[L.QR_YAW_RATE]
    off[L.QG_DELTA0 + 2 * ch + 3] = -r[L.QR_YAW_ACC]


@njit(cache=True)
def engage_reference(t, ep, off, basis, r):
    """Add the engage offset at ``t`` to the mission's reference ``r`` (in place): position and
    its four derivatives, yaw and its two; ``basis`` is scratch (QG_ORDERS, 5)."""
    tau = t - off[L.QG_T_START]
    if tau >= ep[L.QG_T]:
        return
    offset_basis(ep, tau, basis)
    ch = L.QG_CHANNELS
    starts = (L.QR_POS.start, L.QR_VEL.start, L.QR_ACC.start, L.QR_JERK.start, L.QR_SNAP.start)
    for c in range(ch):
        for d in range(5):
            if c == 3 and d > 2:
                break
            o = 0.0
            for j in range(L.QG_ORDERS):
                o += off[L.QG_DELTA0 + ch * j + c] * basis[j, d]
            if c < 3:
                r[starts[d] + c] += o
            else:
                r[L.QR_YAW + d] += o


@njit(cache=True)
def engage_error(t, ep, off, basis, e, lo, hi):
    """Turn the law's position errors ``e[QE_POS]`` (against the flown reference) into the
    errors against the mission's reference (in place), after checking the law's own: returns
    the first position component whose own error is outside ``(lo, hi)``, else −1."""
    offset_basis(ep, t - off[L.QG_T_START], basis)
    own = -1
    for c in range(3):
        ec = e[L.QE_POS.start + c]
        if own < 0 and (ec <= lo[c] or ec >= hi[c]):
            own = c
        o = 0.0
        for j in range(L.QG_ORDERS):
            o += off[L.QG_DELTA0 + L.QG_CHANNELS * j + c] * basis[j, 0]
        e[L.QE_POS.start + c] = ec + o
    return own


#: The phases of :func:`engage_step` (the engine's ``engage`` hook), at every control step
#: of an engaged run: the first control step captures the offsets, then every one flies the
#: blended reference, and after the law's step its errors are turned into the mission's.
ENGAGE_CAPTURE = 0
ENGAGE_FLY = 1
ENGAGE_JUDGE = 2
#: Length of the hook's work array: the offsets (``QG_OFFSET_N``), then the basis (QG_ORDERS, 5).
ENGAGE_WORK_N = L.QG_OFFSET_N + 5 * L.QG_ORDERS


@njit(cache=True)
def engage_step(phase, t, y, r, ep, work, r_fly, e, lo, hi):
    """The engine's ``engage`` hook (signature ``engine.ENGAGE_SIG``) at control step time ``t``.

    ``ENGAGE_CAPTURE`` (the first control step) captures the offsets of the measurement ``y``
    from the mission's reference ``r`` (:func:`engage_capture`), then does ``ENGAGE_FLY``:
    ``r_fly`` is ``r`` with the offset added (:func:`engage_reference`), the reference the law
    flies.  ``ENGAGE_JUDGE`` (after the law's step) turns its errors ``e`` into those against
    the mission's reference and returns the first position component whose own error is outside
    ``(lo, hi)`` (:func:`engage_error`); the other phases return -1.  ``work``
    (``ENGAGE_WORK_N``,) keeps the offsets between calls and the basis' scratch.
    """
    off = work[:L.QG_OFFSET_N]
    basis = work[L.QG_OFFSET_N:].reshape((L.QG_ORDERS, 5))
    if phase == ENGAGE_JUDGE:
        return engage_error(t, ep, off, basis, e, lo, hi)
    if phase == ENGAGE_CAPTURE:
        engage_capture(t, y, r, ep, off)
    for i in range(r.shape[0]):
        r_fly[i] = r[i]
    engage_reference(t, ep, off, basis, r_fly)
    return -1
