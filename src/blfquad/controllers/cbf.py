"""CBF-QP safety filter over the geometric controller.

A Python-level controller (:class:`~blfquad.controllers.base.PythonLevelController`: its step
is a call to the OSQP solver, flown through the engine's object-mode hook at the control rate).

**The CBF-QP filter** (:class:`CBFController`, registry name ``"cbf"``).  The nominal command is
the geometric SE(3) controller's (:mod:`blfquad.controllers.geometric`), read as a commanded
acceleration ``a_nom = F/m̄ − g e3`` of the translational model ``p̈ = a`` (world frame, z up,
``m̄`` the mission's nominal mass).  Per axis ``i`` the position tube ``|p_i − p_d,i| < k_p,i`` is
two barriers, ``h_i± = k_p,i ∓ e_i`` with ``e = p − p_d``, of relative degree 2 in ``a``.  Each is
imposed as an exponential CBF (Nguyen & Sreenath, ACC 2016), equivalently a high-order CBF with
linear class-K functions (Xiao & Belta, CDC 2019):

    ψ1 = ḣ + α1 h,   ψ2 = ψ̇1 + α2 ψ1 = ḧ + (α1 + α2) ḣ + α1 α2 h ≥ δ_i

with ``ḧ = ∓(a_i − a_d,i)`` under the nominal model, and ``δ_i ≥ 0`` (``margin``, m/s²) a robust
margin that keeps the condition for any model error ``|p̈_i − a_i| ≤ δ_i`` (mass mismatch, wind,
payloads; ``δ = 0`` is the textbook filter).  The filter solves, at every control step,

    min_a  ‖a − a_nom‖²
    s.t.   ψ2,i±(a) ≥ δ_i                                  (six barrier conditions, linear in a)
           T_min/m̄ − g ≤ a_z ≤ T_max/(m̄ √(1 + 2c²)) − g   (collective thrust, rotor limits)
           |a_x|, |a_y| ≤ c (a_z + g),  c = tan(max_tilt)  (tilt)

The last two rows are an inner polytope of the thrust cone ``T_min ≤ m̄‖a + g e3‖ ≤ T_max``
(``T = 4 k_f ω²`` at the nominal vehicle's rotor-speed limits), so a feasible ``a`` keeps the
rotors inside their limits at hover attitude.  The filtered ``a`` goes back through the
geometric law's attitude loop (its desired attitude and moments), so the filter changes only the
force the position loop asks for.  The QP (3 variables, 8 rows, constant matrix) is solved by
OSQP (Stellato et al. 2020) with warm starts: only the linear cost and the bounds change.

*Infeasibility* (the barrier conditions cannot hold within the thrust limits, e.g. far outside
the tube or beyond what the rotors can do) is an outcome: with ``on_infeasible="stop"`` (the
default) the run ends there with a message naming the time (outcome ``command not finite``);
with ``"relax"`` the filter flies the thrust-feasible command closest to the barrier conditions
(a QP with slacks, penalty 1e6) and counts the steps in :attr:`CBFController.infeasible_steps`
(of its last run).

References: A. D. Ames et al., "Control barrier functions: theory and applications", ECC 2019;
Q. Nguyen, K. Sreenath, "Exponential control barrier functions for enforcing high
relative-degree safety-critical constraints", ACC 2016; W. Xiao, C. Belta, "Control barrier
functions for systems with high relative degree", CDC 2019; B. Stellato et al., "OSQP: an
operator splitting solver for quadratic programs", Math. Prog. Comp. 2020.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from .. import layout as L
from ..config import MissingExtra
from ..models.quadrotor import GRAVITY, QuadrotorConfig, load_vehicle
from ..sim import engine as E
from .base import MissionLike, PythonLevelController, nominal_values, three_numbers
from .geometric import GeometricController, geometric_step, mission_nominal


def _osqp():
    try:
        import osqp
    except ImportError:  # pragma: no cover - depends on the environment
        raise MissingExtra("the CBF and MPC baselines need OSQP: pip install 'blfquad[baselines]' "
                          "(or pip install osqp)") from None
    return osqp


def osqp_solver(P, q, A, lo, hi):
    """An OSQP problem set up for repeated solves with warm starts (tight tolerances)."""
    import scipy.sparse as sp

    prob = _osqp().OSQP()
    prob.setup(sp.csc_matrix(P), q, sp.csc_matrix(A), lo, hi, verbose=False, warm_starting=True,
               eps_abs=1e-7, eps_rel=1e-7, polishing=False, max_iter=4000)
    return prob


def thrust_limits(vehicle: QuadrotorConfig) -> tuple[float, float]:
    """Collective thrust range (N) at the vehicle's rotor-speed limits, ``4 k_f ω²`` (or four
    times the vehicle's thrust polynomial, :meth:`QuadrotorConfig.rotor_thrust`)."""
    if vehicle.has_thrust_polynomial():
        lo, hi = vehicle.rotor_thrust([vehicle.min_rot_velocity, vehicle.max_rot_velocity])
        return (4.0 * float(lo), 4.0 * float(hi))
    return (4.0 * vehicle.motor_constant * vehicle.min_rot_velocity ** 2,
            4.0 * vehicle.motor_constant * vehicle.max_rot_velocity ** 2)


@dataclasses.dataclass(frozen=True)
class FilterStep:
    """One solve of the CBF-QP: the nominal and filtered accelerations (m/s², world) and
    whether the barrier conditions were feasible within the thrust limits."""

    a_nominal: np.ndarray
    a: np.ndarray
    feasible: bool


def tube_keywords(mission: MissionLike, gains) -> tuple[QuadrotorConfig, dict]:
    """``(nominal, gains)`` of a position-tube controller (CBF, MPC) on ``mission``: the
    mission's nominal model on its vehicle (:func:`~blfquad.controllers.geometric.mission_nominal`)
    and the gains with, unless they set it, the mission's position bounds as
    ``position_bound``."""
    gains = dict(gains)
    nominal = mission_nominal(mission, gains)
    gains.setdefault("position_bound", tuple(mission.spec.bounds.position))
    return nominal, gains


class CBFController(PythonLevelController):
    """CBF-QP safety filter over the geometric controller (see the module docstring).

    Parameters
    ----------
    position_bound : array_like of 3
        The position tube half-widths, m (a mission's bounds).
    nominal : QuadrotorConfig or str, default "pelican"
        The model the filter and the geometric law believe in (mass, inertia, rotor limits).
    alpha : float or array_like of 3, default 4.0
        1/s: both class-K rates ``α1 = α2 = α`` per axis (double root of the exponential CBF).
    margin : float or array_like of 3, default 0.0
        δ, m/s²: the model error the barrier condition is robust to.
    max_tilt : float, default 0.5
        rad, the tilt of the thrust polytope.
    on_infeasible : {"stop", "relax"}
    **geometric
        Gains of the geometric law (``position_gain``, ...).
    """

    name = "cbf"
    plant_kind = "quadrotor"
    command_level = "wrench"
    n_command = L.QU_N
    n_error = L.QE_N
    error_names = L.QE_NAMES

    def __init__(self, position_bound=(0.3, 0.3, 0.16), nominal: QuadrotorConfig | str = "pelican",
                 alpha=4.0, margin=0.0, max_tilt: float = 0.5, on_infeasible: str = "stop",
                 **geometric):
        super().__init__()
        self.nominal = load_vehicle(nominal) if isinstance(nominal, str) else nominal
        self.geometric = GeometricController(nominal=self.nominal, **geometric)
        self.position_bound = three_numbers(position_bound, "CBFController.position_bound")
        self.alpha = three_numbers(alpha, "CBFController.alpha")
        self.margin = three_numbers(margin, "CBFController.margin", zero_ok=True)
        if not 0.0 < float(max_tilt) < math.pi / 2:
            raise ValueError(f"CBFController.max_tilt must be in (0, pi/2) rad, got {max_tilt!r}")
        self.max_tilt = float(max_tilt)
        if on_infeasible not in ("stop", "relax"):
            raise ValueError(f"CBFController.on_infeasible must be 'stop' or 'relax', got "
                             f"{on_infeasible!r}")
        self.on_infeasible = on_infeasible
        self.infeasible_steps = 0
        _osqp()

    def error_bounds(self):
        k = self.position_bound
        return (np.r_[-k, np.full(3, -np.inf)], np.r_[k, np.full(3, np.inf)])

    # --- the filter ---------------------------------------------------------------------------
    def barrier_rows(self, y, r) -> tuple[np.ndarray, np.ndarray]:
        """Bounds ``lo ≤ a ≤ hi`` (m/s², per axis) that the six barrier conditions
        ``ḧ + 2α ḣ + α² h ≥ δ`` of ``h± = k_p ∓ e`` put on the commanded acceleration."""
        e = y[L.QX_POS] - r[L.QR_POS]
        ev = y[L.QX_VEL] - r[L.QR_VEL]
        k1, k0 = 2.0 * self.alpha, self.alpha ** 2
        ad = r[L.QR_ACC]
        hi = ad - k1 * ev + k0 * (self.position_bound - e) - self.margin
        lo = ad - k1 * ev - k0 * (self.position_bound + e) + self.margin
        return lo, hi

    def _input_rows(self):
        m = self.nominal.total_mass()
        t_min, t_max = thrust_limits(self.nominal)
        c = math.tan(self.max_tilt)
        A = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, -c], [-1.0, 0.0, -c], [0.0, 1.0, -c],
                      [0.0, -1.0, -c]])
        lo = np.array([t_min / m - GRAVITY, -np.inf, -np.inf, -np.inf, -np.inf])
        hi = np.array([t_max / (m * math.sqrt(1.0 + 2.0 * c * c)) - GRAVITY] + [c * GRAVITY] * 4)
        return A, lo, hi

    @classmethod
    def for_mission(cls, mission: MissionLike, gains) -> CBFController:
        """On the mission's nominal model, in the mission's position tube
        (:func:`~blfquad.controllers.cbf.tube_keywords`)."""
        nominal, gains = tube_keywords(mission, gains)
        return cls(nominal=nominal, **gains)

    def nominal_model(self) -> dict:
        return nominal_values(self.nominal.mass, self.nominal.inertia)

    def python_session(self) -> Callable:
        return _CBFSession(self)


class _CBFSession:
    """One run of the CBF filter: its OSQP problems (warm-started) and geometric memory."""

    def __init__(self, ctrl: CBFController):
        self.ctrl = ctrl
        self.cp = ctrl.geometric.params()
        self.mem = ctrl.geometric.initial_memory()
        self.m = ctrl.nominal.total_mass()
        self.kx = ctrl.geometric.gains["position_gain"]
        self.kv = ctrl.geometric.gains["velocity_gain"]
        self.r2 = np.zeros(L.QR_N)
        Ain, self.in_lo, self.in_hi = ctrl._input_rows()
        self.A = np.vstack([np.eye(3), Ain])
        lo = np.r_[np.full(3, -1.0), self.in_lo]
        hi = np.r_[np.full(3, 1.0), self.in_hi]
        self.qp = osqp_solver(2.0 * np.eye(3), np.zeros(3), self.A, lo, hi)
        # relaxed problem: variables (a, s), barrier rows lo - s ≤ a ≤ hi + s, s ≥ 0
        P = np.diag([2.0, 2.0, 2.0, 2e6, 2e6, 2e6])
        Ar = np.block([[np.eye(3), np.eye(3)], [np.eye(3), -np.eye(3)],
                       [Ain, np.zeros((Ain.shape[0], 3))], [np.zeros((3, 3)), np.eye(3)]])
        self.relaxed = osqp_solver(P, np.zeros(6), Ar, np.r_[np.full(6, -1.0), self.in_lo,
                                                              np.zeros(3)],
                                   np.r_[np.full(6, 1.0), self.in_hi, np.full(3, np.inf)])
        ctrl.infeasible_steps = 0

    def filter(self, y, r) -> FilterStep:
        """Solve the CBF-QP at measurement ``y`` and reference ``r``."""
        e = y[L.QX_POS] - r[L.QR_POS]
        ev = y[L.QX_VEL] - r[L.QR_VEL]
        a_nom = -(self.kx * e + self.kv * ev) / self.m + r[L.QR_ACC]
        blo, bhi = self.ctrl.barrier_rows(y, r)
        self.qp.update(q=-2.0 * a_nom, l=np.r_[blo, self.in_lo], u=np.r_[bhi, self.in_hi])
        res = self.qp.solve(raise_error=False)
        status = res.info.status
        if status in ("solved", "solved inaccurate") and np.all(np.isfinite(res.x)):
            return FilterStep(a_nom, np.array(res.x, float), True)
        return FilterStep(a_nom, np.full(3, np.nan), False)

    def relax(self, a_nom, y, r) -> np.ndarray:
        blo, bhi = self.ctrl.barrier_rows(y, r)
        self.relaxed.update(q=np.r_[-2.0 * a_nom, np.zeros(3)],
                            l=np.r_[blo, np.full(3, -np.inf), self.in_lo, np.zeros(3)],
                            u=np.r_[np.full(3, np.inf), bhi, self.in_hi, np.full(3, np.inf)])
        res = self.relaxed.solve(raise_error=False)
        return np.array(res.x[:3], float)

    def __call__(self, t, y, r, u, e):
        step = self.filter(y, r)
        a = step.a
        if not step.feasible:
            if self.ctrl.on_infeasible == "stop":
                raise E.ControllerStop(
                    "the CBF-QP was infeasible (the barrier conditions cannot hold within the "
                    "thrust limits) at position error "
                    f"({', '.join(f'{v:.3f}' for v in y[L.QX_POS] - r[L.QR_POS])}) m")
            self.ctrl.infeasible_steps += 1
            a = self.relax(step.a_nominal, y, r)
        # the geometric law with the filtered force: its a_d term carries a + (k_x e + k_v ė)/m̄
        r2 = self.r2
        r2[:] = r
        ep = y[L.QX_POS] - r[L.QR_POS]
        ev = y[L.QX_VEL] - r[L.QR_VEL]
        r2[L.QR_ACC] = a + (self.kx * ep + self.kv * ev) / self.m
        geometric_step(t, y, r2, self.cp, self.mem, u, e)
