"""Computed-torque PID baseline for n-DoF Euler–Lagrange systems.

::

    z = q - q_d,   ż = q̇ - q̇_d,   ζ = ∫ z dt
    τ = M̄(q) (q̈_d - Kd ż - Kp z - Ki ζ) + C̄ q̇ + ḡ + f̄

with the same nominal model (and the same :func:`~blfquad.models.manipulator.el_model_torques`)
as the BLF controllers, so a comparison isolates the feedback law.  With an exact model the error
obeys ``z̈ + Kd ż + Kp z + Ki ζ = -M⁻¹ d``.

"Similarly tuned" (:meth:`ComputedTorquePID.matched_to`): ``Kp``, ``Kd`` are the BLF closed
loop's linearisation at ``z = 0`` (derived in :meth:`blfquad.controllers.blf.BLFController.
linearisation`)::

    Kd = K1 k² + K2,     Kp = K1 K2 k² + 1/k²

and ``Ki = 0`` by default, because the BLF has no integral action: then, for small errors, the
BLF and the PID obey the *same* linear error equation, and any difference between them comes from
the barrier's nonlinearity near the bound — the property the thesis's comparison is about.  A
nonzero ``Ki`` can be passed, but then the PID is no longer the BLF's linearisation.

The integrator uses the time between successive calls (stored in the memory, backward
rectangle rule ``ζ += z Δt``); it has no anti-windup, the baseline is deliberately plain.  The PID
has no bounds of its own: pass the study's bounds to ``simulate(..., bounds=...)`` to measure its
violations without stopping the run.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .. import layout as L
from ..models.manipulator import EL_NDOF, EL_SCRATCH, el_model_params, el_model_torques
from .base import Controller
from .blf import BLFController

#: parameter vector ``cp`` of :func:`pid_step`: the DoF, the gains per joint, the nominal model
PID_PARAMS = L.Layout("pid.params", "parameters of pid_step (computed-torque PID)", [
    L.Field("n", (), "", "degrees of freedom n"),
    L.Field("kp", L.DOF, "1/s^2", "proportional gain"),
    L.Field("ki", L.DOF, "1/s^3", "integral gain"),
    L.Field("kd", L.DOF, "1/s", "derivative gain"),
    L.Field("model", L.REST, "", "nominal model (layout manipulator.params)"),
])
PP_N = PID_PARAMS.offset("n")
PP_HEAD = PID_PARAMS.offset("kp")
_KP, _KI = PID_PARAMS.coefficients("kp"), PID_PARAMS.coefficients("ki")
_KD = PID_PARAMS.coefficients("kd")
_MODEL = PID_PARAMS.coefficients("model")
#: memory of :func:`pid_step`: the last call's time, whether it ran, the integral, scratch
PID_MEMORY = L.Layout("pid.memory", "memory of pid_step", [
    L.Field("t_prev", (), "s", "time of the last call"),
    L.Field("started", (), "flag", "1 once a call has run"),
    L.Field("integral", L.DOF, "rad s", "the error's integral ζ"),
    *EL_SCRATCH.fields,
    L.Field("acc", L.DOF, "rad/s^2", "desired acceleration"),
])
PM_T_PREV = PID_MEMORY.offset("t_prev")
PM_STARTED = PID_MEMORY.offset("started")
PM_HEAD = PID_MEMORY.offset("integral")
_WORK = PID_MEMORY.coefficients(EL_SCRATCH.fields[0].name)
_ACC, _MEM_N = PID_MEMORY.coefficients("acc"), PID_MEMORY.size_coefficients


@njit(cache=True)
def pid_step(t, y, r, cp, mem, u, e):
    """Computed-torque PID (module docstring) in the engine's controller signature.

    ``y = (q, q̇)``, ``r = (q_d, q̇_d, q̈_d)``, ``u = τ`` (N·m), ``e = q - q_d`` (rad).
    """
    n = int(cp[PP_N])
    okp = L.dof_offset(_KP, n)
    oki = L.dof_offset(_KI, n)
    okd = L.dof_offset(_KD, n)
    omod = L.dof_offset(_MODEL, n)
    dt = 0.0
    if mem[PM_STARTED] > 0.0:
        dt = t - mem[PM_T_PREV]
        if dt < 0.0:  # time went backwards (a reused controller): do not integrate
            dt = 0.0
    mem[PM_T_PREV] = t
    mem[PM_STARTED] = 1.0
    integ = mem[PM_HEAD:PM_HEAD + n]
    work = mem[L.dof_offset(_WORK, n):L.dof_offset(_ACC, n)]
    acc = mem[L.dof_offset(_ACC, n):L.dof_offset(_MEM_N, n)]
    for i in range(n):
        z = y[i] - r[i]
        e[i] = z
        integ[i] += z * dt
        zd = y[n + i] - r[n + i]
        acc[i] = r[2 * n + i] - cp[okd + i] * zd - cp[okp + i] * z - cp[oki + i] * integ[i]
    el_model_torques(y[0:n], y[n:2 * n], cp[omod:], acc, work, u)


def _gains(field, value, n, unit, allow_zero=False):
    a = np.asarray(value, float)
    if a.ndim == 0:
        a = np.full(n, float(a))
    bad = a < 0 if allow_zero else a <= 0
    if a.shape != (n,) or not np.all(np.isfinite(a)) or np.any(bad):
        rel = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"ComputedTorquePID.{field} must be {n} finite numbers {rel} {unit}, "
                         f"got {value!r}")
    return a.astype(float)


class ComputedTorquePID(Controller):
    """Computed-torque PID on an n-DoF Euler–Lagrange system (module docstring).

    Parameters
    ----------
    kp : float or array_like, shape (n,)
        s⁻², > 0.
    kd : float or array_like, shape (n,)
        s⁻¹, > 0.
    ki : float or array_like, shape (n,), default 0
        s⁻³, >= 0.
    nominal : ManipulatorConfig or EulerLagrangePlant, optional
        The controller's model (default: the thesis's manipulator without disturbance).
    name : str, default "pid"

    Examples
    --------
    >>> from blfquad.controllers.blf import SymmetricBLF
    >>> pid = ComputedTorquePID.matched_to(SymmetricBLF(kb=0.06))
    >>> pid.kp.round(1), pid.kd.round(1)
    (array([537., 537.]), array([32.2, 32.2]))
    """

    plant_kind = "euler_lagrange"
    command_level = "joint_torque"
    stop_on_violation = False

    def __init__(self, kp, kd, ki=0.0, nominal=None, name: str = "pid"):
        super().__init__()
        if nominal is None:
            from ..models.manipulator import ManipulatorConfig

            nominal = ManipulatorConfig()
        self._model_pp = el_model_params(nominal)
        self.nominal = nominal
        n = int(self._model_pp[EL_NDOF])
        self.kp = _gains("kp", kp, n, "s^-2")
        self.kd = _gains("kd", kd, n, "s^-1")
        self.ki = _gains("ki", ki, n, "s^-3", allow_zero=True)
        self.n = self.n_command = self.n_error = n
        self.error_names = tuple(f"q{i + 1}" for i in range(n))
        self.name = name

    @classmethod
    def matched_to(cls, blf: BLFController, ki=0.0, side: str = "tight",
                   name: str = "pid") -> ComputedTorquePID:
        """The PID whose linear error dynamics equal the BLF's linearisation at ``z = 0``.

        Parameters
        ----------
        blf : BLFController
            Supplies ``K1``, ``K2``, the bounds and the nominal model.
        ki : float or array_like, default 0
            Integral gain, s⁻³ (0: exactly the BLF's linearisation).
        side : {"tight", "upper", "lower"}
            Which bound linearises an asymmetric BLF (see
            :meth:`~blfquad.controllers.blf.BLFController.linearisation`).
        """
        kp, kd = blf.linearisation(side)
        return cls(kp, kd, ki, nominal=blf.nominal, name=name)

    @property
    def step_fn(self):
        return pid_step

    def params(self) -> np.ndarray:
        return np.concatenate([[float(self.n)], self.kp, self.ki, self.kd, self._model_pp])

    def initial_memory(self) -> np.ndarray:
        return np.zeros(PID_MEMORY.size_at(self.n))
