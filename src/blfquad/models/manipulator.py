"""Euler–Lagrange plants: the generic n-DoF form and the thesis's 2-DoF manipulator.

The generic form (thesis eq. 1.x, chapter 2 eq. 2.1) is::

    M(q) q̈ + C(q, q̇) q̇ + g(q) + f(q̇) + d(t) = τ

with ``q`` (n,) joint angles (rad), ``M`` (n, n) the inertia matrix (kg·m²), ``C q̇`` (n,) the
Coriolis/centripetal torques, ``g`` (n,) gravity torques, ``f`` (n,) friction and ``d`` (n,) an
external disturbance (all N·m) and ``τ`` (n,) the joint torques (N·m).  State, reference and
command layouts are those of :func:`blfquad.layout.el_slices`.

One implementation of each equation, shared by plants and model-based controllers
----------------------------------------------------------------------------------
:func:`el_terms` fills ``M``, ``C q̇``, ``g`` and ``f`` from a parameter vector; the plant's
derivative :func:`el_deriv` adds the disturbance :func:`el_disturbance` and solves for ``q̈``
with :func:`solve_small`; controllers call the same :func:`el_terms` on the parameter vector of
their *nominal* model (which never contains ``d``).  Numba cannot cache closures, so instead of
building one derivative per model, :func:`el_terms` dispatches on a model id stored in the
parameter vector: adding an EL model means writing its ``*_terms`` function, one branch in
:func:`el_terms` and a :class:`EulerLagrangePlant` subclass with a ``pack``.

Parameter vector (every EL model)::

    [model id, n, disturbance frequency ω (rad/s),
     Coulomb friction f_c (n, N·m), disturbance amplitude A (n, N·m),
     model-specific block]

with ``f_i = f_c,i sgn(q̇_i)`` (``sgn 0 = 0``) and ``d_i = A_i sin(ω t)``.

The thesis's 2-DoF manipulator (chapter 2, "Simulation and Results", after Roy et al. 2020)
--------------------------------------------------------------------------------------------
Two point masses ``m1``, ``m2`` at the tips of links ``l1``, ``l2``; ``q1`` from the horizontal,
``q2`` relative to link 1; ``h = m2 l1 l2 sin q2``::

    M11 = (m1 + m2) l1² + m2 l2 (l2 + 2 l1 cos q2)
    M12 = M21 = m2 l2 (l2 + l1 cos q2)
    M22 = m2 l2²
    g1 = m1 l1 g cos q1 + m2 g (l2 cos(q1 + q2) + l1 cos q1)
    g2 = m2 g l2 cos(q1 + q2)
    f = 0.5 sgn(q̇),   d = 0.5 sin(0.5 t) on both joints

Coriolis matrix.  The thesis prints (``coriolis="printed"``)::

    C = [[-h q̇2, -h (q̇1 + q̇2)],
         [ 0,      h q̇2      ]]

whose second row gives ``(C q̇)_2 = h q̇2²``.  The Christoffel-consistent matrix for the printed
``M`` (``coriolis="consistent"``, e.g. Spong, Hutchinson & Vidyasagar, *Robot Modeling and
Control*, §7.4) is::

    C = [[-h q̇2, -h (q̇1 + q̇2)],
         [ h q̇1,  0           ]]

giving the centrifugal torque ``(C q̇)_2 = h q̇1²`` of the physical arm.  Only the consistent
matrix makes ``Ṁ - 2C`` skew-symmetric (the property chapter 1 lists); with the printed one
``(Ṁ - 2C)_22 = -2 h q̇2 ≠ 0``.  The default is ``"printed"`` because it is the plant the thesis
simulated; the BLF law of chapter 2 cancels ``C q̇`` through its model and never uses the
skew-symmetry, so both are valid test plants.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
from numba import njit

from .. import layout as L
from ..constants import GRAVITY
from ..sensors.state import Sensor
from .actuators import DirectTorque
from .base import Plant

#: parameter vector of every EL model: header, per-joint blocks, then the model's own block
EL_PARAMS = L.Layout("manipulator.params", "Euler-Lagrange plant / nominal model parameters", [
    L.Field("model", (), "code", "model id, see MODEL_*"),
    L.Field("ndof", (), "", "degrees of freedom n"),
    L.Field("d_omega", (), "rad/s", "disturbance frequency"),
    L.Field("friction", L.DOF, "N m", "Coulomb friction coefficient per joint"),
    L.Field("disturbance", L.DOF, "N m", "disturbance amplitude per joint"),
    L.Field("block", L.REST, "", "the model's own block (TWO_LINK for MODEL_TWO_LINK)"),
])
EL_MODEL = EL_PARAMS.offset("model")  # model id, see MODEL_*
EL_NDOF = EL_PARAMS.offset("ndof")  # n
EL_D_OMEGA = EL_PARAMS.offset("d_omega")  # disturbance frequency, rad/s
EL_HEAD = EL_PARAMS.offset("friction")  # friction (n), disturbance amplitude (n), the block
#: offsets of the per-joint blocks as coefficients in n (layout.dof_offset), for compiled code
_EL_FRICTION = EL_PARAMS.coefficients("friction")
_EL_DISTURBANCE = EL_PARAMS.coefficients("disturbance")
_EL_BLOCK = EL_PARAMS.coefficients("block")

MODEL_TWO_LINK = 1

#: the two-link block, offsets from el_model_offset(2)
TWO_LINK = L.Layout("manipulator.two_link", "block of the two-link arm in manipulator.params", [
    L.Field("m1", (), "kg", "mass of link 1"),
    L.Field("m2", (), "kg", "mass of link 2"),
    L.Field("l1", (), "m", "length of link 1"),
    L.Field("l2", (), "m", "length of link 2"),
    L.Field("gravity", (), "m/s^2", "gravitational acceleration"),
    L.Field("coriolis", (), "code", "CORIOLIS_PRINTED or CORIOLIS_CONSISTENT"),
])
TL_M1, TL_M2 = TWO_LINK.offsets("m1", "m2")
TL_L1, TL_L2 = TWO_LINK.offsets("l1", "l2")
TL_G, TL_CORIOLIS = TWO_LINK.offsets("gravity", "coriolis")
TL_N = TWO_LINK.n
CORIOLIS_PRINTED = 0.0
CORIOLIS_CONSISTENT = 1.0
_CORIOLIS_CODES = {"printed": CORIOLIS_PRINTED, "consistent": CORIOLIS_CONSISTENT}

#: scratch of the EL terms: the mass matrix, then C q̇, g, f and the right-hand side of the solve
EL_SCRATCH = L.Layout("manipulator.scratch", "scratch of el_model_torques and el_deriv", [
    L.Field("M", (L.DOF, L.DOF), "kg m^2", "mass matrix, row-major"),
    L.Field("cqd", L.DOF, "N m", "Coriolis torque C q̇"),
    L.Field("g", L.DOF, "N m", "gravity torque"),
    L.Field("f", L.DOF, "N m", "friction torque"),
    L.Field("b", L.DOF, "N m", "right-hand side of the solve for q̈ (el_deriv)"),
])
_S_M, _S_CQD = EL_SCRATCH.coefficients("M"), EL_SCRATCH.coefficients("cqd")
_S_G, _S_F = EL_SCRATCH.coefficients("g"), EL_SCRATCH.coefficients("f")
_S_B = EL_SCRATCH.coefficients("b")
_S_N = EL_SCRATCH.size_coefficients  # the scratch's length


def el_friction_offset(n: int) -> int:
    """Index of the first Coulomb friction coefficient in an EL parameter vector."""
    return EL_PARAMS.offset("friction", n)


def el_disturbance_offset(n: int) -> int:
    """Index of the first disturbance amplitude in an EL parameter vector."""
    return EL_PARAMS.offset("disturbance", n)


def el_model_offset(n: int) -> int:
    """Index where the model-specific block of an EL parameter vector starts."""
    return EL_PARAMS.offset("block", n)


def el_scratch_size(n: int) -> int:
    """Length of the scratch vector :func:`el_model_torques` needs: M (n²) and four n-vectors."""
    return EL_SCRATCH.size_at(n)


# ---------------------------------------------------------------------------------------------
# compiled equations
# ---------------------------------------------------------------------------------------------
@njit(cache=True)
def solve_small(A, b, n, x):
    """Solve ``A x = b`` for a small dense system by Gaussian elimination with partial pivoting.

    Parameters
    ----------
    A : ndarray, shape (n*n,)
        Row-major matrix; overwritten (used as workspace).
    b : ndarray, shape (n,)
        Right-hand side; overwritten.
    n : int
    x : ndarray, shape (n,)
        Out: the solution.  A singular ``A`` gives non-finite entries (the engine reports them).
    """
    for k in range(n):
        p = k
        big = abs(A[k * n + k])
        for i in range(k + 1, n):
            v = abs(A[i * n + k])
            if v > big:
                big = v
                p = i
        if p != k:
            for j in range(n):
                tmp = A[k * n + j]
                A[k * n + j] = A[p * n + j]
                A[p * n + j] = tmp
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
        piv = A[k * n + k]
        for i in range(k + 1, n):
            m = A[i * n + k] / piv
            if m != 0.0:
                for j in range(k, n):
                    A[i * n + j] -= m * A[k * n + j]
                b[i] -= m * b[k]
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i * n + j] * x[j]
        x[i] = s / A[i * n + i]


@njit(cache=True)
def two_link_coriolis(q, qd, pp, o):
    """Entries ``(C11, C12, C21, C22)`` of the 2-DoF Coriolis matrix, N·m·s.

    ``pp[o + TL_CORIOLIS]`` selects the thesis's printed matrix (0) or the Christoffel-consistent
    one (1); see the module docstring.
    """
    h = pp[o + TL_M2] * pp[o + TL_L1] * pp[o + TL_L2] * np.sin(q[1])
    c11 = -h * qd[1]
    c12 = -h * (qd[0] + qd[1])
    if pp[o + TL_CORIOLIS] == CORIOLIS_CONSISTENT:
        return c11, c12, h * qd[0], 0.0
    return c11, c12, 0.0, h * qd[1]


@njit(cache=True)
def two_link_terms(q, qd, pp, o, M, cqd, g):
    """Inertia ``M`` (4,, row-major, kg·m²), ``C q̇`` (2,) and gravity ``g`` (2,), N·m."""
    m1 = pp[o + TL_M1]
    m2 = pp[o + TL_M2]
    l1 = pp[o + TL_L1]
    l2 = pp[o + TL_L2]
    grav = pp[o + TL_G]
    c2 = np.cos(q[1])
    M[0] = (m1 + m2) * l1 * l1 + m2 * l2 * (l2 + 2.0 * l1 * c2)
    M[1] = m2 * l2 * (l2 + l1 * c2)
    M[2] = M[1]
    M[3] = m2 * l2 * l2
    c11, c12, c21, c22 = two_link_coriolis(q, qd, pp, o)
    cqd[0] = c11 * qd[0] + c12 * qd[1]
    cqd[1] = c21 * qd[0] + c22 * qd[1]
    c1 = np.cos(q[0])
    c12q = np.cos(q[0] + q[1])
    g[0] = m1 * l1 * grav * c1 + m2 * grav * (l2 * c12q + l1 * c1)
    g[1] = m2 * grav * l2 * c12q


@njit(cache=True)
def el_terms(q, qd, pp, M, cqd, g, f):
    """Fill ``M`` (n*n, row-major), ``C q̇``, ``g`` and ``f`` (n each) of the model in ``pp``.

    The single implementation of the EL terms; plants and model-based controllers both call it.
    An unknown model id fills NaN, which the engine reports as a non-finite state or command.
    """
    n = q.shape[0]
    fo = L.dof_offset(_EL_FRICTION, n)
    for i in range(n):
        v = qd[i]
        s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
        f[i] = pp[fo + i] * s
    o = L.dof_offset(_EL_BLOCK, n)
    model = int(pp[EL_MODEL])
    if model == MODEL_TWO_LINK and n == 2:
        two_link_terms(q, qd, pp, o, M, cqd, g)
    else:
        for i in range(n * n):
            M[i] = np.nan
        for i in range(n):
            cqd[i] = np.nan
            g[i] = np.nan


@njit(cache=True)
def el_coriolis_matrix(q, qd, pp, C):
    """Fill the Coriolis matrix ``C`` (n*n, row-major, N·m·s) of the model in ``pp``."""
    n = q.shape[0]
    o = L.dof_offset(_EL_BLOCK, n)
    if int(pp[EL_MODEL]) == MODEL_TWO_LINK and n == 2:
        c11, c12, c21, c22 = two_link_coriolis(q, qd, pp, o)
        C[0] = c11
        C[1] = c12
        C[2] = c21
        C[3] = c22
    else:
        for i in range(n * n):
            C[i] = np.nan


@njit(cache=True)
def el_disturbance(t, pp, d):
    """External disturbance torque ``d_i = A_i sin(ω t)`` (n,), N·m, at time ``t`` (s)."""
    n = d.shape[0]
    s = np.sin(pp[EL_D_OMEGA] * t)
    o = L.dof_offset(_EL_DISTURBANCE, n)
    for i in range(n):
        d[i] = pp[o + i] * s


@njit(cache=True)
def el_model_torques(q, qd, pp, acc, work, tau):
    """``τ = M(q) acc + C(q, q̇) q̇ + g(q) + f(q̇)`` (n,), N·m: the model's inverse dynamics.

    What model-based controllers apply (``acc`` is their desired acceleration, rad/s²); the
    disturbance is not part of any model.  ``work`` is scratch of length
    :func:`el_scratch_size` ``(n)``.
    """
    n = q.shape[0]
    M = work[L.dof_offset(_S_M, n):L.dof_offset(_S_CQD, n)]
    cqd = work[L.dof_offset(_S_CQD, n):L.dof_offset(_S_G, n)]
    g = work[L.dof_offset(_S_G, n):L.dof_offset(_S_F, n)]
    f = work[L.dof_offset(_S_F, n):L.dof_offset(_S_B, n)]
    el_terms(q, qd, pp, M, cqd, g, f)
    for i in range(n):
        s = cqd[i] + g[i] + f[i]
        for j in range(n):
            s += M[i * n + j] * acc[j]
        tau[i] = s


@njit(cache=True)
def el_deriv(t, x, tau, pp, out):
    """Plant derivative ``(q̇, q̈)`` with ``q̈ = M⁻¹ (τ - C q̇ - g - f - d)`` (engine signature).

    Allocates one small scratch vector per call (the engine's plant signature has no workspace;
    for n of a few joints this costs far less than the solve).
    """
    n = x.shape[0] // 2
    w = np.empty(L.dof_offset(_S_N, n))
    M = w[L.dof_offset(_S_M, n):L.dof_offset(_S_CQD, n)]
    cqd = w[L.dof_offset(_S_CQD, n):L.dof_offset(_S_G, n)]
    g = w[L.dof_offset(_S_G, n):L.dof_offset(_S_F, n)]
    f = w[L.dof_offset(_S_F, n):L.dof_offset(_S_B, n)]
    b = w[L.dof_offset(_S_B, n):L.dof_offset(_S_N, n)]
    q = x[0:n]
    qd = x[n:2 * n]
    el_terms(q, qd, pp, M, cqd, g, f)
    el_disturbance(t, pp, out[0:n])  # out[:n] is overwritten by q̇ just below
    for i in range(n):
        b[i] = tau[i] - cqd[i] - g[i] - f[i] - out[i]
        out[i] = qd[i]
    solve_small(M, b, n, out[n:2 * n])


@njit(cache=True)
def el_post_step(x, pp):
    """No projection is needed for joint coordinates."""
    pass


# ---------------------------------------------------------------------------------------------
# configuration and plant objects
# ---------------------------------------------------------------------------------------------
def _positive(owner: str, field: str, value: float, unit: str) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{owner}.{field} must be a finite number > 0 {unit}, got {value!r}")
    return v


def _per_joint(owner: str, field: str, value, n: int, unit: str, allow_zero=True) -> tuple:
    a = np.asarray(value, float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,) or not np.all(np.isfinite(a)) or np.any(a < 0) or (
        not allow_zero and np.any(a == 0)
    ):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{owner}.{field} must be {n} finite numbers {rel} {unit}, got {value!r}")
    return tuple(float(v) for v in a)


@dataclass(frozen=True)
class ManipulatorConfig:
    """Parameters of the 2-DoF manipulator of chapter 2 (defaults: exactly as printed).

    Parameters
    ----------
    m1, m2 : float
        Point masses at the tips of links 1 and 2, kg (10, 5).
    l1, l2 : float
        Link lengths, m (0.2, 0.1).
    gravity : float
        m/s² (9.81).
    friction : tuple of 2 float
        Coulomb friction ``f_v,i`` of ``f_i = f_v,i sgn(q̇_i)``, N·m (0.5, 0.5).
    disturbance_amplitude : tuple of 2 float
        ``A_i`` of ``d_i = A_i sin(ω t)``, N·m (0.5, 0.5).
    disturbance_frequency : float
        ``ω``, rad/s (0.5).
    coriolis : {"printed", "consistent"}
        Which Coriolis matrix (see the module docstring); default the thesis's printed one.
    name : str
        Label for tables and file names.

    Examples
    --------
    >>> cfg = ManipulatorConfig()
    >>> cfg.m1, cfg.coriolis
    (10.0, 'printed')
    >>> heavier = cfg.replace(m2=6.0)   # e.g. a controller's mismatched nominal model
    """

    m1: float = 10.0
    m2: float = 5.0
    l1: float = 0.2
    l2: float = 0.1
    gravity: float = GRAVITY
    friction: tuple[float, float] = (0.5, 0.5)
    disturbance_amplitude: tuple[float, float] = (0.5, 0.5)
    disturbance_frequency: float = 0.5
    coriolis: Literal["printed", "consistent"] = "printed"
    name: str = "manipulator2"

    n = 2  # degrees of freedom (class constant, not a field)

    def __post_init__(self):
        own = "ManipulatorConfig"
        for fld, unit in (("m1", "kg"), ("m2", "kg"), ("l1", "m"), ("l2", "m"),
                          ("gravity", "m/s^2")):
            object.__setattr__(self, fld, _positive(own, fld, getattr(self, fld), unit))
        freq = float(self.disturbance_frequency)
        if not np.isfinite(freq) or freq < 0:
            raise ValueError(f"{own}.disturbance_frequency must be >= 0 rad/s, got "
                             f"{self.disturbance_frequency!r}")
        object.__setattr__(self, "disturbance_frequency", freq)
        object.__setattr__(self, "friction", _per_joint(own, "friction", self.friction, 2, "N m"))
        object.__setattr__(self, "disturbance_amplitude", _per_joint(
            own, "disturbance_amplitude", self.disturbance_amplitude, 2, "N m"))
        if self.coriolis not in _CORIOLIS_CODES:
            raise ValueError(f"{own}.coriolis must be one of {sorted(_CORIOLIS_CODES)}, got "
                             f"{self.coriolis!r}")

    def replace(self, **changes) -> ManipulatorConfig:
        """A validated copy with some fields changed."""
        return replace(self, **changes)

    def without_disturbance(self) -> ManipulatorConfig:
        """A copy with ``d ≡ 0`` (what a controller's nominal model knows)."""
        return replace(self, disturbance_amplitude=(0.0, 0.0))


def pack_manipulator(cfg: ManipulatorConfig) -> np.ndarray:
    """EL parameter vector (see module docstring) of a 2-DoF manipulator configuration."""
    n = cfg.n
    pp = np.zeros(el_model_offset(n) + TL_N)
    pp[EL_MODEL] = MODEL_TWO_LINK
    pp[EL_NDOF] = n
    pp[EL_D_OMEGA] = cfg.disturbance_frequency
    fo, do, o = el_friction_offset(n), el_disturbance_offset(n), el_model_offset(n)
    pp[fo:fo + n] = cfg.friction
    pp[do:do + n] = cfg.disturbance_amplitude
    pp[o + TL_M1] = cfg.m1
    pp[o + TL_M2] = cfg.m2
    pp[o + TL_L1] = cfg.l1
    pp[o + TL_L2] = cfg.l2
    pp[o + TL_G] = cfg.gravity
    pp[o + TL_CORIOLIS] = _CORIOLIS_CODES[cfg.coriolis]
    return pp


class EulerLagrangePlant(Plant):
    """Base of n-DoF Euler–Lagrange plants (state ``(q, q̇)``, input ``τ``).

    Subclasses set ``n``, ``name``, ``config`` and implement :meth:`pack` returning a parameter
    vector that :func:`el_terms` understands.  The compiled derivative, the default sensor
    (perfect ``(q, q̇)``) and the default actuator (unlimited joint torques) are shared.  The
    Python doors below evaluate the same compiled terms, for tests and analysis.
    """

    kind = "euler_lagrange"
    n: int

    @property
    def nx(self) -> int:  # type: ignore[override]
        return 2 * self.n

    @property
    def n_input(self) -> int:  # type: ignore[override]
        return self.n

    @property
    def deriv(self):
        return el_deriv

    @property
    def post_step(self):
        return el_post_step

    def default_sensor(self):
        return Sensor(2 * self.n)

    def default_actuator(self):
        return DirectTorque(self.n)

    # --- Python doors -------------------------------------------------------------------------
    def _qv(self, v, what):
        a = np.ascontiguousarray(v, float)
        if a.shape != (self.n,):
            raise ValueError(f"{what} must have shape ({self.n},), got {a.shape}")
        return a

    def terms(self, q, qd, config=None) -> dict[str, np.ndarray]:
        """``M`` (n, n) kg·m², ``Cqd``, ``g``, ``f`` (n,) N·m at ``(q, q̇)`` (rad, rad/s)."""
        q, qd = self._qv(q, "q"), self._qv(qd, "qd")
        pp = self.pack(config) if config is not None else self.params()
        n = self.n
        M, cqd, g, f = np.empty(n * n), np.empty(n), np.empty(n), np.empty(n)
        el_terms(q, qd, pp, M, cqd, g, f)
        return {"M": M.reshape(n, n), "Cqd": cqd, "g": g, "f": f}

    def mass_matrix(self, q) -> np.ndarray:
        """Inertia matrix ``M(q)``, shape (n, n), kg·m²."""
        return self.terms(q, np.zeros(self.n))["M"]

    def coriolis_matrix(self, q, qd) -> np.ndarray:
        """Coriolis matrix ``C(q, q̇)``, shape (n, n), N·m·s."""
        C = np.empty(self.n * self.n)
        el_coriolis_matrix(self._qv(q, "q"), self._qv(qd, "qd"), self.params(), C)
        return C.reshape(self.n, self.n)

    def disturbance(self, t: float) -> np.ndarray:
        """Disturbance torque ``d(t)``, shape (n,), N·m."""
        d = np.empty(self.n)
        el_disturbance(float(t), self.params(), d)
        return d

    def rest_state(self, q=None) -> np.ndarray:
        """State at rest at joint angles ``q`` (rad, default zero), shape (2n,)."""
        x = np.zeros(2 * self.n)
        if q is not None:
            x[: self.n] = self._qv(q, "q")
        return x


class ManipulatorPlant(EulerLagrangePlant):
    """The simulated 2-DoF manipulator of chapter 2 (equations in the module docstring).

    Parameters
    ----------
    config : ManipulatorConfig, optional
        Default: the thesis's values with its printed Coriolis matrix.

    Examples
    --------
    >>> plant = ManipulatorPlant()
    >>> x = plant.rest_state()
    >>> tau = plant.terms(x[:2], x[2:])["g"]       # hold the arm against gravity
    >>> a = plant.derivative(0.0, x, tau)[2:]      # d(0) = 0, f(0) = 0: no acceleration
    >>> bool(np.allclose(a, 0.0))
    True
    """

    n = 2

    def __init__(self, config: ManipulatorConfig | None = None):
        self.config = config if config is not None else ManipulatorConfig()
        if not isinstance(self.config, ManipulatorConfig):
            raise ValueError(f"ManipulatorPlant.config must be a ManipulatorConfig, got "
                             f"{type(self.config).__name__}")
        self.name = self.config.name

    def pack(self, config: ManipulatorConfig) -> np.ndarray:
        return pack_manipulator(config)


def el_model_params(model) -> np.ndarray:
    """Parameter vector of a controller's nominal model.

    Parameters
    ----------
    model : ManipulatorConfig or EulerLagrangePlant
        The model the controller believes in; its disturbance is dropped (no controller knows
        ``d``).

    Returns
    -------
    ndarray
        EL parameter vector with zero disturbance amplitude.
    """
    if isinstance(model, ManipulatorConfig):
        pp = pack_manipulator(model)
    elif isinstance(model, EulerLagrangePlant):
        pp = model.params()
    else:
        raise ValueError(f"nominal model must be a ManipulatorConfig or an EulerLagrangePlant, "
                         f"got {type(model).__name__}")
    n = int(pp[EL_NDOF])
    do = el_disturbance_offset(n)
    pp[do:do + n] = 0.0
    return pp
