"""Rotor allocation: wrench (collective thrust, body moments) <-> rotor speeds, in one place.

For rotor ``i`` at hub ``r_i`` (body axes, from O) with spin ``s_i`` (+1 CCW)::

    [T, Mx, My, Mz]ᵀ = A w²,   A[:, i] = k_f [1, r_iy, -r_ix, -s_i k_m]

(moments about O).  The allocator inverts ``A``; when ``A⁻¹ u`` leaves ``[w_min², w_max²]`` it
keeps the rotors in range in one of two ways (:data:`ALLOCATIONS`, the vehicle's
``[rotors] allocation``):

``"clip"``
    each rotor's ``w²`` clipped alone (what RotorS's controllers do): simple, but a saturated
    rotor takes whatever the clipping leaves of every axis, roll and pitch included.
``"attitude-priority"``
    roll/pitch moments first, then the collective thrust, the yaw moment last
    (:func:`allocate_attitude_priority`, the priorities of PX4's and Betaflight's mixers).

Both report how often and by how much the wrench they deliver differs from the one commanded
(``sat``, layout ``SAT_*``).

A vehicle whose thrust is a polynomial ``k_f w² + k_1 w + k_0`` (the identified Crazyflies) is
allocated by the same algebra in the *virtual speed* ``v``, ``v² = g(w) = w² + (k_1/k_f) w +
k_0/k_f`` (so the thrust is ``k_f v²`` and ``A`` is unchanged); the limits become
``sqrt(g(w_min))`` and ``sqrt(g(w_max))``, and :func:`allocate` returns ``w = g⁻¹(v²)``.  For a
plain ``k_f w²`` vehicle ``v = w`` and nothing changes.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numba import carray, njit

from .. import layout as L
from ..sim.scratch import stack_f64

#: the allocations a vehicle may use, by name, and their code in ``ap[QA_MODE]``
ALLOCATIONS = {"clip": L.QA_MODE_CLIP, "attitude-priority": L.QA_MODE_ATTITUDE_PRIORITY}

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


def _thrust_poly(cfg) -> tuple[float, float]:
    """``(b1, b0) = (k_1/k_f, k_0/k_f)`` of the vehicle's thrust polynomial (0, 0 if none)."""
    kf = cfg.motor_constant
    return (getattr(cfg, "thrust_linear", 0.0) / kf, getattr(cfg, "thrust_offset", 0.0) / kf)


def virtual_speed(cfg, w):
    """The virtual speed ``v = sqrt(g(w))`` (rad/s) of rotor speeds ``w`` (module docstring)."""
    b1, b0 = _thrust_poly(cfg)
    w = np.asarray(w, float)
    if b1 == 0.0 and b0 == 0.0:
        return w
    return np.sqrt(w * w + b1 * w + b0)


def allocation_matrix(cfg: RotorGeometry) -> np.ndarray:
    """``A`` (4, 4) with ``wrench = A @ w**2`` for the vehicle's rotor geometry."""
    r = cfg.rotor_positions()
    kf, km = cfg.motor_constant, cfg.moment_constant
    return kf * np.array(
        [np.ones(4), r[:, 1], -r[:, 0], -km * np.asarray(cfg.directions, float)]
    )


def pack_allocation(cfg: RotorGeometry, allocation: str | None = None) -> np.ndarray:
    """Allocator parameter vector (layout ``QA_*``), shape ``(QA_N,)``.

    Parameters
    ----------
    cfg : RotorGeometry
        The vehicle's rotor geometry, motor constants and speed limits.
    allocation : {"clip", "attitude-priority"}, optional
        How the rotors' limits are met; default the vehicle's own ``allocation`` (``"clip"`` for
        a geometry that names none).
    """
    mode = allocation if allocation is not None else getattr(cfg, "allocation", "clip")
    if mode not in ALLOCATIONS:
        raise ValueError(f"allocation must be one of {list(ALLOCATIONS)}, got {mode!r}")
    A = allocation_matrix(cfg)
    ap = np.zeros(L.QA_N)
    ainv = np.linalg.inv(A)
    ap[L.QA_AINV] = ainv.ravel()
    ap[L.QA_A] = A.ravel()
    b1, b0 = _thrust_poly(cfg)
    if b1 == 0.0 and b0 == 0.0:
        ap[L.QA_W_MIN] = cfg.min_rot_velocity
        ap[L.QA_W_MAX] = cfg.max_rot_velocity
    else:
        ap[L.QA_W_MIN] = float(virtual_speed(cfg, cfg.min_rot_velocity))
        ap[L.QA_W_MAX] = float(virtual_speed(cfg, cfg.max_rot_velocity))
        ap[L.QA_THRUST_POLY] = (b1, b0)
    ap[L.QA_MODE] = ALLOCATIONS[mode]
    if mode == "attitude-priority":
        # the algorithm needs the zero-moment wrench to be deliverable with some collective:
        # every rotor's w² grows with the thrust (b_i > 0) and [lo/b_i, hi/b_i] intersect
        b = ainv[:, 0]
        lo, hi = ap[L.QA_W_MIN] ** 2, ap[L.QA_W_MAX] ** 2
        if np.any(b <= 0) or np.max(lo / b) > np.min(hi / b):
            raise ValueError(f"allocation 'attitude-priority' needs every rotor's w² to grow with "
                             f"the collective thrust and a thrust with zero moments in range; "
                             f"A⁻¹'s thrust column is {b.tolist()}")
    return ap


@njit(cache=True, inline="always")
def record_saturation(u, ap, w_cmd, sat, clipped):
    """Count one control step in ``sat`` (layout ``SAT_*``) and, if ``clipped``, the norm of
    (delivered - commanded) wrench ``A w_cmd² - u`` (N, N·m mixed) and its thrust part (N)."""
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


@njit(cache=True)
def allocate(u, ap, w_cmd, sat):
    """Wrench command ``u`` (4,) (N, N·m) -> rotor-speed command ``w_cmd`` (4,) (rad/s) in
    ``[w_min, w_max]``; updates ``sat``.  The engine's ``actuate`` role.

    ``ap[QA_MODE]`` chooses how: :data:`~blfquad.layout.QA_MODE_CLIP` clips each rotor's
    ``w² = (A⁻¹ u)_i`` to ``[w_min², w_max²]`` alone (:func:`allocate_clip`);
    :data:`~blfquad.layout.QA_MODE_ATTITUDE_PRIORITY` is :func:`allocate_attitude_priority`.
    Both work in the virtual speed ``v`` (module docstring); a thrust polynomial's ``w =
    g⁻¹(v²)`` is taken last.

    Parameters
    ----------
    u : ndarray, shape (4,)
        Wrench command: collective thrust (N) along body z, body moments (N·m) about O.
    ap : ndarray, shape (QA_N,)
        Allocator parameters (:func:`pack_allocation`, layout ``QA_*``).
    w_cmd : ndarray, shape (4,)
        Out: rotor-speed commands, rad/s, in the order of the vehicle's ``directions``.
    sat : ndarray, shape (SAT_N,)
        In/out: saturation statistics (layout ``SAT_*``).  ``SAT_CALLS`` counts calls,
        ``SAT_STEPS`` the calls whose delivered wrench differs from ``u``, ``SAT_SUM``
        accumulates the norm of (commanded - delivered) wrench (N, N·m mixed) and ``SAT_MAX``
        keeps the largest thrust shortfall/excess in one step (N).
    """
    if ap[L.QA_MODE] == L.QA_MODE_ATTITUDE_PRIORITY:
        allocate_attitude_priority(u, ap, w_cmd, sat)
    else:
        allocate_clip(u, ap, w_cmd, sat)
    _rotor_speeds(ap, w_cmd)


@njit(cache=True, inline="always")
def _rotor_speeds(ap, w_cmd):
    """The virtual speeds ``w_cmd`` -> rotor speeds ``w = g⁻¹(v²)``, in place (module
    docstring; nothing for a ``k_f w²`` vehicle)."""
    b1 = ap[L.QA_TP0]
    b0 = ap[L.QA_TP0 + 1]
    if b1 != 0.0 or b0 != 0.0:
        for i in range(4):
            w_cmd[i] = 0.5 * (-b1 + np.sqrt(b1 * b1 - 4.0 * (b0 - w_cmd[i] * w_cmd[i])))


@njit(cache=True)
def actuate_clip(u, ap, w_cmd, sat):
    """:func:`allocate` of a ``"clip"`` vehicle (``ap[QA_MODE]`` is ``QA_MODE_CLIP``): the
    engine's ``actuate`` role of :class:`RotorAllocator` in that mode, which compiles the clip
    path alone (a first flight does not compile the other mode's).  Arguments as
    :func:`allocate`."""
    allocate_clip(u, ap, w_cmd, sat)
    _rotor_speeds(ap, w_cmd)


@njit(cache=True)
def actuate_attitude_priority(u, ap, w_cmd, sat):
    """:func:`allocate` of an ``"attitude-priority"`` vehicle (``ap[QA_MODE]`` is
    ``QA_MODE_ATTITUDE_PRIORITY``), as :func:`actuate_clip`."""
    allocate_attitude_priority(u, ap, w_cmd, sat)
    _rotor_speeds(ap, w_cmd)


@njit(cache=True, inline="always")
def allocate_clip(u, ap, w_cmd, sat):
    """Each rotor's ``v² = (A⁻¹ u)_i`` clipped to ``[v_min², v_max²]`` alone; out: the virtual
    speeds ``v`` (= the rotor speeds for a ``k_f w²`` vehicle).  Arguments as :func:`allocate`."""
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
    record_saturation(u, ap, w_cmd, sat, clipped)


@njit(cache=True)
def _largest_fit(base, d, b, lo, hi):
    """The largest ``t`` in ``[0, 1]`` for which some collective ``c`` keeps every
    ``base_i + t d_i + c b_i`` in ``[lo, hi]`` (all (4,); ``b_i > 0``; ``t = 0`` must fit).

    Rotor ``i`` admits ``c ∈ [(lo - base_i - t d_i)/b_i, (hi - base_i - t d_i)/b_i]``; the four
    intervals meet iff every lower end is below every upper end, for each pair ``(i, j)``::

        t (d_j/b_j - d_i/b_i) <= (hi - base_j)/b_j - (lo - base_i)/b_i

    so ``t* = min(1, min over pairs with d_j/b_j > d_i/b_i of the ratio)``, clamped at 0 against
    rounding.
    """
    t = 1.0
    for i in range(4):
        for j in range(4):
            h = d[j] / b[j] - d[i] / b[i]
            if h > 0.0:
                g = (hi - base[j]) / b[j] - (lo - base[i]) / b[i]
                if g < t * h:
                    t = g / h
    return max(t, 0.0)


@njit(cache=True)
def allocate_attitude_priority(u, ap, w_cmd, sat):
    """Attitude-priority allocation: roll/pitch first, collective thrust next, yaw last.

    Called by :func:`allocate` (the engine's ``actuate`` role); its ``w`` are the virtual speeds
    ``v`` (module docstring: the rotor speeds for a ``k_f w²`` vehicle).  With
    ``b = A⁻¹ e_T`` (A⁻¹'s thrust column, ``b_i > 0``),
    ``ρ_i = (A⁻¹)_{i1} Mx + (A⁻¹)_{i2} My`` (roll/pitch) and ``γ_i = (A⁻¹)_{i3} Mz`` (yaw), the
    rotors are commanded::

        w_i² = c b_i + s ρ_i + μ γ_i,     lo = w_min² <= w_i² <= hi = w_max²

    with the scale ``s``, the yaw fraction ``μ`` and the collective ``c`` (N) chosen in turn:

    0. ``w² = A⁻¹ u`` is kept as it is when every rotor is in range (the exact inverse:
       ``s = μ = 1``, ``c = T``), and when ``u`` is not finite (as ``"clip"`` does).
    1. ``s* = max {s ∈ [0, 1] : some c fits with μ = 0}``: roll/pitch are delivered exactly
       whenever they fit with any collective, and otherwise scaled down uniformly (their
       direction kept) to the most that fits.
    2. ``μ* = max {μ ∈ [0, 1] : some c fits with s = s*}``: the largest fraction of the
       commanded yaw moment that fits once roll/pitch are fixed, the collective free to shift to
       make room for it.
    3. ``c* = clamp(T, [c_lo, c_hi])``, the collective nearest the commanded thrust ``T`` in the
       interval that fits ``s*, μ*``: ``c_lo = max_i (lo - s*ρ_i - μ*γ_i)/b_i`` and
       ``c_hi = min_i (hi - s*ρ_i - μ*γ_i)/b_i``.  (When ``μ* < 1`` or ``s* < 1`` the interval
       is a single point: the moments decide the collective.)

    Steps 1 and 2 are the analytic feasible-interval computation of :func:`_largest_fit` (no
    iteration).  Finally each ``w_i²`` is clipped to ``[lo, hi]``, which only removes rounding
    (about 1e-16 relative).  The delivered roll/pitch moments are ``s*`` times the commanded,
    the yaw moment ``μ*`` times the commanded (same sign), so the wrench differs from ``u`` only
    along what had to give.  ``sat`` is updated as by :func:`allocate` (a step counts as
    saturated when step 0 did not apply).

    Parameters
    ----------
    u, ap, w_cmd, sat
        As :func:`allocate` (wrench (4,) N and N·m; parameters (QA_N,); out rotor speeds (4,)
        rad/s; statistics (SAT_N,)).
    """
    lo = ap[L.QA_W_MIN] ** 2
    hi = ap[L.QA_W_MAX] ** 2
    w2 = carray(stack_f64(4), (4,))
    inside = True
    finite = True
    for j in range(4):
        if not np.isfinite(u[j]):
            finite = False
    for i in range(4):
        v = 0.0
        for j in range(4):
            v += ap[L.QA_AINV0 + 4 * i + j] * u[j]
        if v < lo or v > hi:
            inside = False
        w2[i] = v
    if finite and not inside:
        b = carray(stack_f64(4), (4,))
        rp = carray(stack_f64(4), (4,))
        yw = carray(stack_f64(4), (4,))
        zero = carray(stack_f64(4), (4,))
        for i in range(4):
            a0 = L.QA_AINV0 + 4 * i
            b[i] = ap[a0]
            rp[i] = ap[a0 + 1] * u[L.QU_M0] + ap[a0 + 2] * u[L.QU_M0 + 1]
            yw[i] = ap[a0 + 3] * u[L.QU_M0 + 2]
            zero[i] = 0.0
        s = _largest_fit(zero, rp, b, lo, hi)           # 1. roll/pitch scale
        for i in range(4):
            rp[i] *= s
        mu = _largest_fit(rp, yw, b, lo, hi)            # 2. yaw fraction
        c_lo, c_hi = -np.inf, np.inf                    # 3. the collective nearest T
        for i in range(4):
            m = rp[i] + mu * yw[i]
            rp[i] = m
            c_lo = max(c_lo, (lo - m) / b[i])
            c_hi = min(c_hi, (hi - m) / b[i])
        c = min(max(u[0], c_lo), c_hi)
        for i in range(4):
            w2[i] = min(max(c * b[i] + rp[i], lo), hi)
    for i in range(4):
        w_cmd[i] = np.sqrt(w2[i])
    record_saturation(u, ap, w_cmd, sat, finite and not inside)


#: the engine's ``actuate`` role of each allocation (:func:`allocate` for that ``QA_MODE``)
ACTUATE = {"clip": actuate_clip, "attitude-priority": actuate_attitude_priority}


class RotorAllocator:
    """The actuator stage of a quadrotor: wrench commands to rotor-speed commands.

    Parameters
    ----------
    config : RotorGeometry
        The vehicle's *nominal* geometry and motor constants (what the flight software knows).
    allocation : {"clip", "attitude-priority"}, optional
        How the rotors' speed limits are met (module docstring); default the vehicle's own
        ``allocation`` (a :class:`~blfquad.models.quadrotor.QuadrotorConfig` field).
    """

    n_command = 4
    n_input = 4
    command_level = "wrench"

    def __init__(self, config: RotorGeometry, allocation: str | None = None):
        self.config = config
        self.allocation = allocation if allocation is not None else \
            getattr(config, "allocation", "clip")
        self.A = allocation_matrix(config)
        self._ap = pack_allocation(config, self.allocation)  # checks the allocation's name

    @property
    def fn(self):
        """The engine's ``actuate`` role: :func:`allocate` of this allocator's mode alone
        (:data:`ACTUATE`; :func:`allocate` itself would compile both modes' code)."""
        return ACTUATE[self.allocation]

    def params(self) -> np.ndarray:
        return self._ap.copy()

    def rotor_speeds(self, wrench) -> tuple[np.ndarray, bool]:
        """Rotor speeds (rad/s) for a wrench (N, N·m) and whether the wrench they deliver
        differs from ``wrench`` (some rotor's limit was met)."""
        w = np.empty(4)
        sat = np.zeros(L.SAT_N)
        self.fn(np.asarray(wrench, float), self._ap, w, sat)
        return w, bool(sat[L.SAT_STEPS] > 0)

    def wrench(self, rotor_speeds) -> np.ndarray:
        """Wrench (T, Mx, My, Mz) of rotor speeds (rad/s) — the forward map (the nominal one:
        the yaw moment is ``k_m`` × thrust)."""
        return self.A @ virtual_speed(self.config, rotor_speeds) ** 2
