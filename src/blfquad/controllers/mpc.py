"""Linear MPC of the translational error on the hover-linearised model (OSQP, warm starts).

Registry name ``"mpc"``; a :class:`~blfquad.controllers.base.PythonLevelController` (flown through
the engine's Python-level hook at the control rate, slower than compiled controllers).

**Model.**  Linearised at hover, the position error ``e = p − p_d`` (world, z up) of a quadrotor
whose attitude loop tracks the commanded acceleration ``a`` obeys the double integrator
``ë = a − a_d + d`` per axis; the input is the acceleration deviation ``w = a − a_d`` (m/s²) and
``d`` a constant disturbance estimate (below).  Discretised exactly under zero-order hold with the
prediction step ``T_s`` (default 0.05 s)::

    x_{k+1} = A x_k + B (w_k + d),   x = (e, ė) ∈ R⁶,  A = [[I, T_s I], [0, I]],
    B = [[T_s²/2 I], [T_s I]]

**Problem** solved at every control step (horizon ``N``, default 20 steps = 1 s)::

    min  Σ_{k<N} (x_kᵀ Q x_k + w_kᵀ R w_k) + x_Nᵀ P x_N + Σ_{k=1..N} (ρ₁ 1ᵀ s_k + ρ₂ ‖s_k‖²)
    s.t. x_0 = measured (e, ė);  the dynamics above;
         |e_{k,i}| ≤ k_p,i + s_{k,i},  s_k ≥ 0                     (error bounds, k = 1..N)
         T_min/m̄ − g ≤ a_z ≤ T_max/(m̄ √(1 + 2c²)) − g,
         |a_x|, |a_y| ≤ c (a_z + g),   a = w_k + a_d(t + k T_s)      (thrust limits, tilt c)

``P`` is the discrete Riccati solution of ``(A, B, Q, R)`` (LQR terminal cost).  The error
bounds are state constraints made soft by an exact penalty (ρ₁ = 1e4 per m, ρ₂ = 1e4): when the
hard-constrained problem is feasible the slacks are zero and the solution is the hard one; when
it is not (a disturbance has pushed the error out) the MPC still returns the command that
brings it back fastest, and counts the step in :attr:`MPCController.relaxed_steps`.  The thrust
polytope is the CBF filter's (an inner approximation of the cone ``T ≤ T_max``, see
:mod:`blfquad.controllers.cbf`), with ``T = 4 k_f ω²`` at the nominal vehicle's rotor limits.
The reference acceleration along the horizon is the reference's Taylor expansion
``a_d + j_d τ + s_d τ²/2`` (the controller sees only the reference at ``t``).

**Disturbance estimate** (offset-free MPC, Pannocchia & Rawlings 2003): ``d`` low-passes the
apparent model error ``(ė_t − ė_{t−Δ})/Δ − w_{t−Δ}`` with time constant
``disturbance_time_constant`` (default 0.5 s; ``0`` turns it off), so a payload or a wrong nominal
mass leaves no steady offset.  The first input ``a = w_0 + a_d`` is flown through the geometric
controller's attitude loop (desired attitude from ``F = m̄ (a + g e3)``, moments), with the
mission's nominal mass ``m̄``.  Solver: OSQP (Stellato et al. 2020); the constraint matrix is
constant, only the bounds change, and each solve starts from the previous solution.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .. import layout as L
from ..models.quadrotor import GRAVITY, QuadrotorConfig, load_vehicle
from .base import MissionLike, PythonLevelController, nominal_values, three_numbers
from .cbf import osqp_solver, thrust_limits, tube_keywords
from .geometric import GeometricController, geometric_step


def hover_model(Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the ZOH-discretised triple double integrator, state ``(e, ė)``."""
    I3 = np.eye(3)
    A = np.block([[I3, Ts * I3], [np.zeros((3, 3)), I3]])
    B = np.vstack([0.5 * Ts * Ts * I3, Ts * I3])
    return A, B


def dare(A, B, Q, R, iters: int = 5000, tol: float = 1e-12) -> np.ndarray:
    """Discrete algebraic Riccati solution by fixed-point iteration."""
    P = Q.copy()
    for _ in range(iters):
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        Pn = Q + A.T @ P @ (A - B @ K)
        if np.max(np.abs(Pn - P)) < tol * max(1.0, np.max(np.abs(P))):
            return Pn
        P = Pn
    return P


class MPCController(PythonLevelController):
    """Linear MPC of the position error with error-bound state constraints (module docstring).

    Parameters
    ----------
    position_bound : array_like of 3
        Error bounds, m (the mission's), as state constraints.
    nominal : QuadrotorConfig or str
        The model it believes in (mass m̄, inertia for the attitude loop, rotor limits).
    horizon : int, default 20
    step : float, default 0.05
        Prediction step ``T_s``, s.
    position_weight, velocity_weight : float or array_like of 3
        Diagonal of ``Q`` (1/m², s²/m²); defaults 40 and 4.
    input_weight : float, default 0.5
        ``R = input_weight · I`` (s⁴/m²).
    max_tilt : float, default 0.5
        rad.
    disturbance_time_constant : float, default 0.5
        s; 0 turns the disturbance estimate off.
    **geometric
        Gains of the attitude loop (``attitude_gain``, ``rate_gain``).
    """

    name = "mpc"
    plant_kind = "quadrotor"
    command_level = "wrench"
    n_command = L.QU_N
    n_error = L.QE_N
    error_names = L.QE_NAMES

    def __init__(self, position_bound=(0.3, 0.3, 0.16), nominal: QuadrotorConfig | str = "pelican",
                 horizon: int = 20, step: float = 0.05, position_weight=40.0,
                 velocity_weight=4.0, input_weight: float = 0.5, max_tilt: float = 0.5,
                 disturbance_time_constant: float = 0.5, **geometric):
        super().__init__()
        self.nominal = load_vehicle(nominal) if isinstance(nominal, str) else nominal
        self.geometric = GeometricController(nominal=self.nominal, **geometric)
        self.position_bound = three_numbers(position_bound, "MPCController.position_bound")
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f"MPCController.horizon must be an integer >= 1, got {horizon!r}")
        self.horizon = int(horizon)
        for nm, v in (("step", step), ("input_weight", input_weight)):
            if not (math.isfinite(float(v)) and float(v) > 0):
                raise ValueError(f"MPCController.{nm} must be a number > 0, got {v!r}")
        self.step = float(step)
        self.Q = np.diag(np.r_[np.broadcast_to(np.asarray(position_weight, float), (3,)),
                               np.broadcast_to(np.asarray(velocity_weight, float), (3,))])
        if not np.all(np.isfinite(np.diag(self.Q))) or np.any(np.diag(self.Q) < 0):
            raise ValueError("MPCController: position_weight and velocity_weight must be >= 0")
        self.R = float(input_weight) * np.eye(3)
        if not 0.0 < float(max_tilt) < math.pi / 2:
            raise ValueError(f"MPCController.max_tilt must be in (0, pi/2) rad, got {max_tilt!r}")
        self.max_tilt = float(max_tilt)
        if not float(disturbance_time_constant) >= 0:
            raise ValueError("MPCController.disturbance_time_constant must be >= 0 s, got "
                             f"{disturbance_time_constant!r}")
        self.tau_d = float(disturbance_time_constant)
        self.relaxed_steps = 0
        self.A, self.B = hover_model(self.step)
        self.P = dare(self.A, self.B, self.Q, self.R)

    def error_bounds(self):
        k = self.position_bound
        return (np.r_[-k, np.full(3, -np.inf)], np.r_[k, np.full(3, np.inf)])

    @classmethod
    def for_mission(cls, mission: MissionLike, gains) -> MPCController:
        """On the mission's nominal model, in the mission's position tube
        (:func:`~blfquad.controllers.cbf.tube_keywords`)."""
        nominal, gains = tube_keywords(mission, gains)
        return cls(nominal=nominal, **gains)

    def nominal_model(self) -> dict:
        return nominal_values(self.nominal.mass, self.nominal.inertia)

    def python_session(self) -> Callable:
        return MPCSession(self)


class MPCSession:
    """One run of the MPC: its OSQP problem (warm-started), disturbance estimate and the
    attitude loop's memory.  :meth:`solve` is the MPC alone (for tests)."""

    RHO1, RHO2 = 1e4, 1e4

    def __init__(self, ctrl: MPCController):
        self.ctrl = c = ctrl
        N, nx, nu = c.horizon, 6, 3
        self.N = N
        self.m = c.nominal.total_mass()
        t_min, t_max = thrust_limits(c.nominal)
        self.cc = cc = math.tan(c.max_tilt)
        self.az_lo = t_min / self.m - GRAVITY
        self.az_hi = t_max / (self.m * math.sqrt(1.0 + 2.0 * cc * cc)) - GRAVITY
        nX, nU, nS = nx * (N + 1), nu * N, 3 * N
        self.nX, self.nU, self.nS = nX, nU, nS
        nz = nX + nU + nS
        P = np.zeros((nz, nz))
        for k in range(N):
            P[k * nx:(k + 1) * nx, k * nx:(k + 1) * nx] = c.Q
            P[nX + k * nu:nX + (k + 1) * nu, nX + k * nu:nX + (k + 1) * nu] = c.R
        P[N * nx:, N * nx:][:nx, :nx] = c.P
        P[nX + nU:, nX + nU:] = self.RHO2 * np.eye(nS)
        self.q = np.r_[np.zeros(nX + nU), np.full(nS, self.RHO1)]
        rows = []
        # x0 = measured
        A0 = np.zeros((nx, nz))
        A0[:, :nx] = np.eye(nx)
        rows.append(A0)
        # dynamics: x_{k+1} - A x_k - B u_k = B d
        Ad = np.zeros((nx * N, nz))
        for k in range(N):
            Ad[k * nx:(k + 1) * nx, (k + 1) * nx:(k + 2) * nx] = np.eye(nx)
            Ad[k * nx:(k + 1) * nx, k * nx:(k + 1) * nx] = -c.A
            Ad[k * nx:(k + 1) * nx, nX + k * nu:nX + (k + 1) * nu] = -c.B
        rows.append(Ad)
        # soft error bounds, k = 1..N: e - s <= kp and e + s >= -kp; s >= 0
        Ae = np.zeros((6 * N, nz))
        for k in range(N):
            for i in range(3):
                Ae[6 * k + i, (k + 1) * nx + i] = 1.0
                Ae[6 * k + i, nX + nU + 3 * k + i] = -1.0
                Ae[6 * k + 3 + i, (k + 1) * nx + i] = 1.0
                Ae[6 * k + 3 + i, nX + nU + 3 * k + i] = 1.0
        rows.append(Ae)
        As = np.zeros((nS, nz))
        As[:, nX + nU:] = np.eye(nS)
        rows.append(As)
        # input polytope per stage (rows in w: a = w + a_d)
        Ai = np.zeros((5 * N, nz))
        poly = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, -cc], [-1.0, 0.0, -cc], [0.0, 1.0, -cc],
                         [0.0, -1.0, -cc]])
        for k in range(N):
            Ai[5 * k:5 * k + 5, nX + k * nu:nX + (k + 1) * nu] = poly
        rows.append(Ai)
        self.Acon = np.vstack(rows)
        self.poly = poly
        self.nrow = self.Acon.shape[0]
        self.r_x0 = slice(0, nx)
        self.r_dyn = slice(nx, nx + nx * N)
        self.r_err = slice(nx + nx * N, nx + nx * N + 6 * N)
        self.r_s = slice(self.r_err.stop, self.r_err.stop + nS)
        self.r_in = slice(self.r_s.stop, self.r_s.stop + 5 * N)
        lo, hi = self._bounds(np.zeros(6), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))
        self.qp = osqp_solver(2.0 * P, self.q, self.Acon, lo, hi)
        self.d = np.zeros(3)
        self.prev_ev: np.ndarray | None = None
        self.prev_w = np.zeros(3)
        self.prev_t = 0.0
        self.cp = c.geometric.params()
        self.mem = c.geometric.initial_memory()
        self.kx = c.geometric.gains["position_gain"]
        self.kv = c.geometric.gains["velocity_gain"]
        self.r2 = np.zeros(L.QR_N)
        c.relaxed_steps = 0

    def _bounds(self, x0, d, ad, jd, sd):
        N, c = self.N, self.ctrl
        lo = np.empty(self.nrow)
        hi = np.empty(self.nrow)
        lo[self.r_x0] = hi[self.r_x0] = x0
        bd = c.B @ d
        lo[self.r_dyn] = hi[self.r_dyn] = np.tile(bd, N)
        kp = c.position_bound
        lo[self.r_err] = np.tile(np.r_[np.full(3, -np.inf), -kp], N)
        hi[self.r_err] = np.tile(np.r_[kp, np.full(3, np.inf)], N)
        lo[self.r_s] = 0.0
        hi[self.r_s] = np.inf
        cc, g = self.cc, GRAVITY
        for k in range(N):
            tau = k * c.step
            a = ad + jd * tau + 0.5 * sd * tau * tau
            off = self.poly @ a  # rows of poly applied to a_d
            base = self.r_in.start + 5 * k
            lo[base] = self.az_lo - off[0]
            hi[base] = self.az_hi - off[0]
            lo[base + 1:base + 5] = -np.inf
            hi[base + 1:base + 5] = cc * g - off[1:]
        return lo, hi

    def solve(self, x0, d=None, ad=None, jd=None, sd=None):
        """Solve the MPC from error state ``x0 = (e, ė)``; returns ``(W (N, 3), X (N+1, 6),
        S (N, 3), status)``."""
        z3 = np.zeros(3)
        lo, hi = self._bounds(np.asarray(x0, float), z3 if d is None else d,
                              z3 if ad is None else ad, z3 if jd is None else jd,
                              z3 if sd is None else sd)
        self.qp.update(l=lo, u=hi)
        res = self.qp.solve(raise_error=False)
        z = np.asarray(res.x, float)
        X = z[:self.nX].reshape(self.N + 1, 6)
        W = z[self.nX:self.nX + self.nU].reshape(self.N, 3)
        S = z[self.nX + self.nU:].reshape(self.N, 3)
        return W, X, S, res.info.status

    def __call__(self, t, y, r, u, e):
        ep = y[L.QX_POS] - r[L.QR_POS]
        ev = y[L.QX_VEL] - r[L.QR_VEL]
        if self.ctrl.tau_d > 0 and self.prev_ev is not None and t > self.prev_t:
            dt = t - self.prev_t
            seen = (ev - self.prev_ev) / dt - self.prev_w
            self.d += min(1.0, dt / self.ctrl.tau_d) * (seen - self.d)
        W, _, S, status = self.solve(np.r_[ep, ev], self.d, r[L.QR_ACC], r[L.QR_JERK],
                                     r[L.QR_SNAP])
        w = W[0]
        if status not in ("solved", "solved inaccurate") or not np.all(np.isfinite(w)):
            w = -(self.kx * ep + self.kv * ev) / self.m  # the geometric position law
        if np.max(S) > 1e-6:
            self.ctrl.relaxed_steps += 1
        # flown input: a = w + a_d (the prediction already holds the model error d)
        a = w + r[L.QR_ACC]
        self.prev_ev, self.prev_w, self.prev_t = ev.copy(), w.copy(), t
        r2 = self.r2
        r2[:] = r
        r2[L.QR_ACC] = a + (self.kx * ep + self.kv * ev) / self.m
        geometric_step(t, y, r2, self.cp, self.mem, u, e)
