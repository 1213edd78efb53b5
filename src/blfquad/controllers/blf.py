"""Barrier-Lyapunov-function (BLF) tracking controllers for n-DoF Euler–Lagrange systems.

Chapter 2 of the thesis (after Tee, Ge & Tay, *Automatica* 45(4), 2009).  With the tracking
error ``z1 = q - q_d`` and, per joint, the barrier gain ``D_i = 1 / (k_i² - z1,i²)``::

    α   = -D⁻¹ K1 z1 + q̇_d                 (virtual velocity)
    z2  = q̇ - α
    u   = α̇ - K2 z2 - D z1                 (desired joint acceleration)
    τ   = M̄(q) u + H̄(q, q̇),   H̄ = C̄ q̇ + ḡ + f̄

``M̄, C̄, ḡ, f̄`` are the controller's *nominal* model (:func:`blfquad.models.manipulator.el_terms`
evaluated on its own parameters); the disturbance ``d`` is unknown to it.

α̇ is computed analytically, not by differentiating a signal: ``D⁻¹ = diag(k_i² - z1,i²)`` so
``α_i = -K1,i (k_i² - z1,i²) z1,i + q̇_d,i`` and::

    α̇_i = -K1,i (k_i² - 3 z1,i²) ż1,i + q̈_d,i,     ż1 = q̇ - q̇_d

with the measured ``q̇`` and the reference's exact ``q̇_d, q̈_d``.

Symmetric bounds (:class:`SymmetricBLF`): ``k_i = k_b,i`` and the guarantee ``|z1,i| < k_b,i``.
Asymmetric bounds (:class:`AsymmetricBLF`): ``k_i = k_b,i`` for ``z1,i > 0`` and ``k_a,i`` for
``z1,i <= 0``, guaranteeing ``-k_a,i < z1,i < k_b,i``.  **Thesis misprint**: the printed ``D_2``
repeats ``k_b`` in both terms (so ``k_a`` would never be used); the form implemented here, with
``k_a`` on the negative side, is the one of Tee, Ge & Tay (2009) and the one the thesis's own
asymmetric BLF (eq. of ``V_1`` with ``log(k_a²/(k_a² - z²))``) differentiates to.

With the log BLF ``V = Σ ½ log(k_i²/(k_i² - z1,i²)) + ½ z2ᵀz2`` and an exact model this gives
``V̇ = -z1ᵀK1z1 - z2ᵀK2z2 - z2ᵀM⁻¹d``, so ``V̇ <= |M⁻¹d|²/(4 min K2)``: ``V`` stays finite for
all finite time, hence the bounds hold, for every bounded disturbance and every gain.  The law is
undefined on and outside the bounds, so :attr:`stop_on_violation` is True and the command there
is NaN.

Sampled implementation.  The guarantee is a continuous-time one.  Under a zero-order hold the
barrier term ``D z1`` grows without limit near the bound and the held command can carry the error
across it within one control period.  ``V(0)`` contains ``½ z2(0)²``, so a large initial velocity
error pushes the error close to the bound even in continuous time.  On the thesis's arm at 1 kHz,
400 random starts with ``|z1(0)| <= 0.9 k`` and ``|ż1(0)| <= 1 rad/s`` (gains 0.1 to 3 times the
defaults) all stayed inside (worst peak/bound 0.993).  With ``|ż1(0)|`` up to 3 rad/s, 155 of 400
crossed within the first 0.8 s; some of those stay inside at 10 kHz, others come within 1e-4 of
the bound even at 100 kHz.

Linearisation at ``z1 = 0`` (used to tune the PID baseline, see
:meth:`BLFController.linearisation`): ``α - q̇_d ≈ -K1 k² z1``, ``D z1 ≈ z1/k²`` and the error
obeys ``z̈1 + (K1 k² + K2) ż1 + (K1 K2 k² + 1/k²) z1 = -M⁻¹ d``.

Default gains (not printed in the thesis; chosen here): ``K1 = 4500 rad⁻²·s⁻¹`` and
``K2 = 16 s⁻¹`` for every joint.  For the thesis's symmetric bound ``k_b = 0.06 rad`` they make
the two loop rates equal (``K1 k_b² = 16.2 s⁻¹ ≈ K2``) and the linearised error dynamics
``ω_n ≈ 23 rad/s, ζ ≈ 0.70``: a well-damped response whose natural frequency (3.7 Hz) is about
270 times below a 1 kHz control rate, so the zero-order hold is negligible away from the bounds.
The choice was made from this linear criterion alone, before any comparison with the PID.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L
from ..models.manipulator import EL_NDOF, EL_SCRATCH, el_model_params, el_model_torques
from .base import Command, Controller

DEFAULT_K1 = 4500.0  # rad⁻² s⁻¹, see module docstring
DEFAULT_K2 = 16.0  # s⁻¹

#: parameter vector ``cp`` of :func:`blf_step`: the DoF, the gains per joint, the nominal model
BLF_PARAMS = L.Layout("blf.params", "parameters of blf_step (n-DoF BLF)", [
    L.Field("n", (), "", "degrees of freedom n"),
    L.Field("k_b", L.DOF, "rad", "upper error bound per joint"),
    L.Field("k_a", L.DOF, "rad", "lower error bound (magnitude) per joint"),
    L.Field("K1", L.DOF, "rad^-2 s^-1", "gain K1"),
    L.Field("K2", L.DOF, "1/s", "gain K2"),
    L.Field("model", L.REST, "", "nominal model (layout manipulator.params)"),
])
BP_N = BLF_PARAMS.offset("n")
BP_HEAD = BLF_PARAMS.offset("k_b")
_KB, _KA = BLF_PARAMS.coefficients("k_b"), BLF_PARAMS.coefficients("k_a")
_K1, _K2 = BLF_PARAMS.coefficients("K1"), BLF_PARAMS.coefficients("K2")
_MODEL = BLF_PARAMS.coefficients("model")
#: memory of :func:`blf_step`, scratch: the nominal terms, then the desired acceleration
BLF_MEMORY = L.Layout("blf.memory", "memory (scratch) of blf_step", [
    *EL_SCRATCH.fields,
    L.Field("acc", L.DOF, "rad/s^2", "desired acceleration"),
])
_ACC = BLF_MEMORY.coefficients("acc")
_MEM_N = BLF_MEMORY.size_coefficients


@njit(cache=True)
def blf_step(t, y, r, cp, mem, u, e):
    """The BLF law (module docstring) in the engine's controller signature.

    ``y = (q, q̇)`` (2n), ``r = (q_d, q̇_d, q̈_d)`` (3n), ``u = τ`` (n, N·m), ``e = z1`` (n, rad).
    ``mem`` is scratch: the nominal terms (n² + 4n) then the desired acceleration (n).
    Outside the bounds the command is NaN (the law is undefined there).
    """
    n = int(cp[BP_N])
    okb = L.dof_offset(_KB, n)
    oka = L.dof_offset(_KA, n)
    ok1 = L.dof_offset(_K1, n)
    ok2 = L.dof_offset(_K2, n)
    omod = L.dof_offset(_MODEL, n)
    work = mem[:L.dof_offset(_ACC, n)]
    acc = mem[L.dof_offset(_ACC, n):L.dof_offset(_MEM_N, n)]
    inside = True
    for i in range(n):
        z1 = y[i] - r[i]
        e[i] = z1
        k = cp[okb + i] if z1 > 0.0 else cp[oka + i]
        gap = k * k - z1 * z1  # = 1 / D_i
        if gap <= 0.0:
            inside = False
            continue
        k1 = cp[ok1 + i]
        zd = y[n + i] - r[n + i]  # ż1 = q̇ - q̇_d
        alpha = -k1 * gap * z1 + r[n + i]
        z2 = y[n + i] - alpha
        alpha_dot = -k1 * (k * k - 3.0 * z1 * z1) * zd + r[2 * n + i]
        acc[i] = alpha_dot - cp[ok2 + i] * z2 - z1 / gap
    if not inside:
        for i in range(n):
            u[i] = np.nan
        return
    el_model_torques(y[0:n], y[n:2 * n], cp[omod:], acc, work, u)


def _gain_vector(owner: str, field: str, value, n: int, unit: str) -> np.ndarray:
    a = np.asarray(value, float)
    if a.ndim == 2:  # a diagonal matrix, as the thesis writes K1, K2
        if a.shape != (n, n) or np.any(a != np.diag(np.diag(a))):
            raise ValueError(f"{owner}.{field} must be a diagonal {n}x{n} matrix or {n} numbers, "
                             f"got {value!r}")
        a = np.diag(a)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"{owner}.{field} must be {n} finite numbers > 0 {unit}, got {value!r}")
    return a.astype(float)


class BLFController(Controller):
    """Shared implementation of :class:`SymmetricBLF` and :class:`AsymmetricBLF`.

    Attributes
    ----------
    kb, ka : ndarray, shape (n,)
        Upper and (magnitude of the) lower error bounds, rad.
    K1, K2 : ndarray, shape (n,)
        Diagonals of the gain matrices, rad⁻²·s⁻¹ and s⁻¹.
    nominal : ManipulatorConfig or EulerLagrangePlant
        The controller's model.
    error_names : tuple of str
        ``("q1", ..., "qn")``.
    """

    plant_kind = "euler_lagrange"
    command_level = "joint_torque"
    stop_on_violation = True

    def __init__(self, kb, ka, K1, K2, nominal, name):
        super().__init__()
        if nominal is None:
            from ..models.manipulator import ManipulatorConfig

            nominal = ManipulatorConfig()
        self._model_pp = el_model_params(nominal)  # validates the type
        self.nominal = nominal
        n = int(self._model_pp[EL_NDOF])
        own = type(self).__name__
        self.kb = _gain_vector(own, "kb", kb, n, "rad")
        self.ka = _gain_vector(own, "ka", ka, n, "rad")
        self.K1 = _gain_vector(own, "K1", K1, n, "rad^-2 s^-1")
        self.K2 = _gain_vector(own, "K2", K2, n, "s^-1")
        self.n = self.n_command = self.n_error = n
        self.error_names = tuple(f"q{i + 1}" for i in range(n))
        self.name = name

    @property
    def step_fn(self):
        return blf_step

    def params(self) -> np.ndarray:
        return np.concatenate([[float(self.n)], self.kb, self.ka, self.K1, self.K2,
                               self._model_pp])

    def initial_memory(self) -> np.ndarray:
        return np.zeros(BLF_MEMORY.size_at(self.n))

    def error_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(-k_a, k_b)`` (rad); ``k_a = k_b`` for the symmetric law."""
        return -self.ka.copy(), self.kb.copy()

    def barrier_gain(self, z1) -> np.ndarray:
        """Diagonal of ``D(z1)``, rad⁻²: ``1/(k_b² - z²)`` for ``z > 0``, else ``1/(k_a² - z²)``."""
        z = np.asarray(z1, float)
        k = np.where(z > 0, self.kb, self.ka)
        gap = k * k - z * z
        if np.any(gap <= 0):
            raise ValueError(f"z1 = {z.tolist()} rad is outside the bounds (-{self.ka.tolist()}, "
                             f"{self.kb.tolist()}) where D is undefined")
        return 1.0 / gap

    def linearisation(self, side: str = "tight") -> tuple[np.ndarray, np.ndarray]:
        """Stiffness and damping of the closed-loop error dynamics linearised at ``z1 = 0``.

        ``z̈1 + Kd ż1 + Kp z1 = -M⁻¹ d`` with ``Kd = K1 k² + K2`` (s⁻¹) and
        ``Kp = K1 K2 k² + 1/k²`` (s⁻²): from ``α - q̇_d = -K1 (k² - z1²) z1 ≈ -K1 k² z1``,
        ``α̇ - q̈_d ≈ -K1 k² ż1`` and ``D z1 ≈ z1/k²`` in ``z̈1 = u - q̈_d - M⁻¹d`` (exact model).

        Parameters
        ----------
        side : {"tight", "upper", "lower"}
            Which bound sets ``k``: the asymmetric law is piecewise linear at 0 (``k_b`` for
            positive errors, ``k_a`` for negative ones).  ``"tight"`` uses ``min(k_a, k_b)``, the
            side where the bound is closest.  Irrelevant for the symmetric law.

        Returns
        -------
        Kp, Kd : ndarray, shape (n,)
        """
        if side == "tight":
            k = np.minimum(self.ka, self.kb)
        elif side == "upper":
            k = self.kb
        elif side == "lower":
            k = self.ka
        else:
            raise ValueError(f"side must be 'tight', 'upper' or 'lower', got {side!r}")
        return self.K1 * self.K2 * k**2 + 1.0 / k**2, self.K1 * k**2 + self.K2

    def update(self, t: float, measurement, reference, *,
               outside_bounds: str = "raise") -> Command:
        """One command outside the engine; raises ``ValueError`` outside the bounds
        (:meth:`Controller.update <blfquad.controllers.base.Controller.update>`).

        Parameters
        ----------
        t : float
            s.
        measurement : array_like, shape (2n,)
            ``(q, q̇)``, rad and rad/s.
        reference : array_like, shape (3n,)
            ``(q_d, q̇_d, q̈_d)``.
        outside_bounds : {"raise", "warn", "compute"}
            As for every controller, but ``"raise"`` by default: an error on or beyond the
            bounds, where the BLF law is undefined, is refused.
        """
        return super().update(t, measurement, reference, outside_bounds=outside_bounds)


class SymmetricBLF(BLFController):
    """BLF tracking control with symmetric bounds ``|q_i - q_d,i| < k_b,i`` (thesis eq. 2.5).

    Parameters
    ----------
    kb : float or array_like, shape (n,)
        Error bound per joint, rad, > 0.
    K1 : float, array_like (n,) or diagonal (n, n), default 4500
        rad⁻²·s⁻¹, > 0.
    K2 : float, array_like (n,) or diagonal (n, n), default 16
        s⁻¹, > 0.
    nominal : ManipulatorConfig or EulerLagrangePlant, optional
        The controller's model (default: the thesis's manipulator, i.e. the plant without its
        disturbance).  Pass a different configuration to study model mismatch.
    name : str, default "blf"

    Examples
    --------
    >>> from blfquad.models.manipulator import ManipulatorConfig
    >>> ctrl = SymmetricBLF(kb=0.06)
    >>> ctrl.error_bounds()
    (array([-0.06, -0.06]), array([0.06, 0.06]))
    >>> mismatched = SymmetricBLF(kb=0.06, nominal=ManipulatorConfig(m2=4.0))
    """

    def __init__(self, kb, K1=DEFAULT_K1, K2=DEFAULT_K2, nominal=None, name: str = "blf"):
        kb_arr = np.asarray(kb, float)
        super().__init__(kb, kb_arr, K1, K2, nominal, name)


class AsymmetricBLF(BLFController):
    """BLF tracking control with asymmetric bounds ``-k_a,i < q_i - q_d,i < k_b,i`` (eq. 2.6).

    Uses ``k_b`` for positive and ``k_a`` for negative errors (Tee, Ge & Tay 2009; the thesis's
    printed ``D_2`` repeats ``k_b``, a misprint — see the module docstring).

    Parameters
    ----------
    ka : float or array_like, shape (n,)
        Magnitude of the lower bound per joint, rad, > 0.
    kb : float or array_like, shape (n,)
        Upper bound per joint, rad, > 0.
    K1, K2, nominal, name
        As for :class:`SymmetricBLF`.

    Examples
    --------
    >>> ctrl = AsymmetricBLF(ka=0.06, kb=0.1)
    >>> ctrl.barrier_gain([0.05, -0.05]).round(1)   # 1/(0.1² - 0.05²), 1/(0.06² - 0.05²)
    array([133.3, 909.1])
    """

    def __init__(self, ka, kb, K1=DEFAULT_K1, K2=DEFAULT_K2, nominal=None, name: str = "blf"):
        super().__init__(kb, ka, K1, K2, nominal, name)
