"""Bridge to RotorPy (3.x): our controllers on its vehicles, our plant in its simulation loop.

`RotorPy <https://github.com/spencerfolk/rotorpy>`_ is a Python multirotor simulator widely used
in research.  This module speaks its interfaces without importing it, so ``blfquad`` imports
without the optional extra:

* :func:`convert_params` turns a RotorPy vehicle dictionary (e.g.
  ``rotorpy.vehicles.hummingbird_params.quad_params``) into our :class:`QuadrotorConfig`, and
  records how RotorPy numbers the rotors relative to our layouts;
* :class:`RotorPyController` wraps any of our quadrotor controllers as a RotorPy controller
  (``update(t, state, flat_output) -> control dict``) at either abstraction level RotorPy's
  ``Multirotor`` accepts from a wrench controller: ``cmd_motor_speeds`` or ``cmd_ctbm``;
* :class:`BlfquadMultirotor` is our plant behind RotorPy's vehicle interface
  (``initial_state``, ``step(state, control, t_step)``, ``statedot``), so RotorPy's ``simulate`` /
  ``Environment`` can fly *any* RotorPy controller on our dynamics — the closed-loop cross-check.

Conventions (ours vs RotorPy's; both SI, world z up, body z along the thrust):

==================  ===============================  ====================================
quantity            blfquad                          RotorPy
==================  ===============================  ====================================
quaternion          scalar first ``(w, x, y, z)``    scalar last ``[i, j, k, w]``
rotor order         layout order (``"x"``: FL, BL,   ``rotor_pos`` dict order (Hummingbird:
                    BR, FR; ``"plus"``: F, L, B, R)  FL, FR, BR, BL)
spin sign           ``+1`` = CCW seen from above     ``rotor_directions`` = sign of the
                    (reaction torque −z)             reaction torque (``+1`` → +z, i.e. CW)
yaw moment          ``k_m`` in m (torque/thrust)     ``k_m`` in N·m/(rad/s)²
motor lag           ``τ_up``, ``τ_down``             one ``tau_m``
==================  ===============================  ====================================

What our plant does not model of RotorPy's aerodynamics (kept in
:attr:`VehicleConversion.unmodelled`): parasitic frame drag ``c_D{x,y,z}``, the induced-inflow
part ``k_z`` of the rotor-drag matrix (the z row of RotorPy's H-force), translational lift
``k_h`` and the flapping moment ``k_flap``.  RotorPy's in-plane rotor drag ``k_d`` is exactly our
RotorS H-force ``−|ω| c_d v⊥`` with ``c_d = k_d``.  ``docs/rotorpy.md`` gives measured effects.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from dataclasses import dataclass, field

import numpy as np
from numba import njit, types
from numba.core.types import FunctionType

from .. import layout as L
from ..controllers.attitude import desired_attitude
from ..controllers.base import Controller
from ..models.quadrotor import GRAVITY, QuadrotorConfig, QuadrotorPlant
from ..models.rotors import RotorAllocator
from ..rotations import euler_to_quat_np, rot_to_euler
from ..sim import engine as E

#: RotorPy aerodynamic coefficients our plant has no term for (name -> what it is).
UNMODELLED_AERO = {
    "c_Dx": "parasitic frame drag, body x, N/(m/s)^2",
    "c_Dy": "parasitic frame drag, body y, N/(m/s)^2",
    "c_Dz": "parasitic frame drag, body z, N/(m/s)^2",
    "k_z": "induced inflow (z row of the rotor-drag matrix), N/((rad/s)(m/s))",
    "k_h": "translational lift, N/(m/s)^2",
    "k_flap": "blade-flapping moment, N·m/((rad/s)(m/s))",
}

#: Control abstractions a wrench-level controller can serve, and that our plant accepts.
ABSTRACTIONS = ("cmd_motor_speeds", "cmd_ctbm")
_VEHICLE_ABSTRACTIONS = ("cmd_motor_speeds", "cmd_motor_thrusts", "cmd_ctbm")


def _require_rotorpy():
    try:
        import rotorpy  # noqa: F401
    except ImportError as err:  # pragma: no cover - exercised only without the extra
        from ..config import MissingExtra

        raise MissingExtra(
            "this needs RotorPy, the optional extra: pip install 'blfquad[rotorpy]' "
            "(or pip install 'rotorpy>=3,<4')"
        ) from err


def hummingbird_params() -> dict:
    """RotorPy's AscTec Hummingbird dictionary (``rotorpy.vehicles.hummingbird_params``), a copy.

    Raises
    ------
    ImportError
        If RotorPy is not installed.
    """
    _require_rotorpy()
    from rotorpy.vehicles.hummingbird_params import quad_params

    return copy.deepcopy(quad_params)


# ---------------------------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VehicleConversion:
    """A RotorPy vehicle dictionary expressed as a blfquad vehicle.

    Attributes
    ----------
    config : QuadrotorConfig
        Our configuration of the same vehicle.
    order : ndarray of int, shape (4,)
        ``order[j]`` is the RotorPy rotor index of our rotor ``j``: ours = theirs[order].
    rotor_keys : tuple of str
        RotorPy's rotor names in its order (keys of ``rotor_pos``).
    unmodelled : dict
        RotorPy aerodynamic coefficients that are non-zero in the dictionary but have no term in
        our plant (name -> value); empty when the conversion is exact.
    """

    config: QuadrotorConfig
    order: np.ndarray
    rotor_keys: tuple
    unmodelled: dict = field(default_factory=dict)

    def to_rotorpy(self, rotor_values) -> np.ndarray:
        """Per-rotor values (speeds rad/s, thrusts N) from our order to RotorPy's, shape (4,)."""
        out = np.empty(4)
        out[self.order] = np.asarray(rotor_values, float)
        return out

    def from_rotorpy(self, rotor_values) -> np.ndarray:
        """Per-rotor values from RotorPy's order to ours, shape (4,)."""
        return np.asarray(rotor_values, float)[self.order]


def convert_params(quad_params: dict, *, aero: bool = True, name: str = "rotorpy",
                   height: float = 0.1, tol: float = 1e-6) -> VehicleConversion:
    """Convert a RotorPy ``quad_params`` dictionary to a :class:`QuadrotorConfig`.

    Parameters
    ----------
    quad_params : dict
        RotorPy vehicle parameters (keys as in ``rotorpy/vehicles/hummingbird_params.py``).
    aero : bool, default True
        Carry RotorPy's in-plane rotor drag ``k_d`` over as our ``rotor_drag_coefficient``
        (the only aerodynamic term both plants share); False gives a drag-free vehicle, the
        counterpart of ``Multirotor(..., aero=False)``.
    name : str
        Name of the resulting configuration.
    height : float, default 0.1
        Body height for our collision footprint, m (RotorPy has no such field).
    tol : float, default 1e-6
        Relative tolerance (of the arm length) for recognising the rotor geometry as one of our
        layouts.

    Returns
    -------
    VehicleConversion

    Raises
    ------
    ValueError
        If the vehicle is not a quadrotor with a diagonal inertia and rotors on a "plus" or "x"
        layout at one height (our configuration cannot express anything else), naming the value.
    """
    n = int(quad_params["num_rotors"])
    if n != 4:
        raise ValueError(f"blfquad models quadrotors; num_rotors = {n}")
    off = {k: float(quad_params.get(k, 0.0)) for k in ("Ixy", "Ixz", "Iyz")}
    if any(v != 0.0 for v in off.values()):
        raise ValueError(f"our QuadrotorConfig has a diagonal inertia; RotorPy gives {off} kg m^2")
    keys = tuple(quad_params["rotor_pos"])
    pos = np.array([np.asarray(quad_params["rotor_pos"][k], float) for k in keys])
    arm = float(np.mean(np.hypot(pos[:, 0], pos[:, 1])))
    top = float(np.mean(pos[:, 2]))
    k_eta = float(quad_params["k_eta"])
    dirs_rp = np.asarray(quad_params["rotor_directions"], float)
    tau = float(quad_params["tau_m"])
    base = QuadrotorConfig(
        name=name, layout="x", mass=float(quad_params["mass"]),
        inertia=(float(quad_params["Ixx"]), float(quad_params["Iyy"]), float(quad_params["Izz"])),
        arm_length=arm, rotor_offset_top=top,
        rotor_radius=float(quad_params.get("rotor_radius", 0.1)), height=float(height),
        directions=(1, -1, 1, -1),  # placeholder, set below once the order is known
        motor_constant=k_eta,
        # RotorPy's yaw torque is k_m w² = (k_m / k_eta) * thrust: our moment constant in m
        moment_constant=float(quad_params["k_m"]) / k_eta,
        time_constant_up=tau, time_constant_down=tau,
        max_rot_velocity=float(quad_params["rotor_speed_max"]),
        min_rot_velocity=float(quad_params["rotor_speed_min"]),
        rotor_drag_coefficient=float(quad_params.get("k_d", 0.0)) if aero else 0.0,
        rolling_moment_coefficient=0.0,
    )
    order = None
    for layout in ("x", "plus"):
        cand = dataclasses.replace(base, layout=layout).rotor_positions()
        # RotorPy index of each of our rotors, if every hub matches one of ours
        d = np.linalg.norm(cand[:, None, :] - pos[None, :, :], axis=2)
        idx = np.argmin(d, axis=1)
        if np.all(d[np.arange(4), idx] <= tol * arm) and len(set(idx.tolist())) == 4:
            order, base = idx, dataclasses.replace(base, layout=layout)
            break
    if order is None:
        raise ValueError(
            "RotorPy rotor positions "
            f"{np.array2string(pos, precision=4)} m are neither our 'plus' nor 'x' layout at one "
            "height; QuadrotorConfig would need explicit rotor positions to express them"
        )
    if sorted(dirs_rp.tolist()) != [-1.0, -1.0, 1.0, 1.0]:
        raise ValueError(f"rotor_directions must be two +1 and two -1, got {dirs_rp}")
    # RotorPy's +1 rotor puts +z reaction torque on the body, i.e. it spins CW: our -1
    d0, d1, d2, d3 = (int(-dirs_rp[i]) for i in order)  # order: one index per rotor
    cfg = dataclasses.replace(base, directions=(d0, d1, d2, d3))
    unmodelled = {k: float(quad_params.get(k, 0.0)) for k in UNMODELLED_AERO
                  if aero and float(quad_params.get(k, 0.0)) != 0.0}
    return VehicleConversion(cfg, order.astype(np.int64), keys, unmodelled)


# ---------------------------------------------------------------------------------------------
# state, measurement and reference conversion
# ---------------------------------------------------------------------------------------------
#: RotorPy ``SE3Control``'s position and velocity gains (1/s², 1/s, per axis), fixed in its code.
SE3_POSITION_GAINS = (6.5, 6.5, 15.0)
SE3_VELOCITY_GAINS = (4.0, 4.0, 9.0)


def geometric_like_se3control(quad_params: dict, conversion: VehicleConversion):
    """Our geometric SE(3) controller with the gains RotorPy's ``SE3Control`` flies
    ``quad_params`` with: the same law (Lee et al. 2010), its gains in our units
    (``k_x = m·kp_pos``, ``k_v = m·kd_pos``, ``k_R = J·kp_att``, ``k_Ω = J·kd_att``; its
    defaults 310 and 57 when the parameters leave the attitude gains out)."""
    from ..controllers.geometric import GeometricController

    cfg = conversion.config
    J = np.array(cfg.inertia)
    return GeometricController(cfg, position_gain=cfg.mass * np.array(SE3_POSITION_GAINS),
                               velocity_gain=cfg.mass * np.array(SE3_VELOCITY_GAINS),
                               attitude_gain=quad_params.get("kp_att", 310.0) * J,
                               rate_gain=quad_params.get("kd_att", 57.0) * J)


def measurement_from_state(state: dict) -> np.ndarray:
    """Our measurement ``y`` (13,) from a RotorPy state dict.

    Parameters
    ----------
    state : dict
        ``x`` position (m, world), ``v`` velocity (m/s, world), ``q`` quaternion ``[i, j, k, w]``
        body -> world, ``w`` body rates (rad/s, body axes).
    """
    y = np.empty(L.QY_N)
    y[L.QX_POS] = state["x"]
    y[L.QX_VEL] = state["v"]
    q = np.asarray(state["q"], float)
    y[L.QX_Q0] = q[3]
    y[L.QX_Q0 + 1:L.QX_Q0 + 4] = q[:3]
    y[L.QX_OMEGA] = state["w"]
    return y


def reference_from_flat(flat_output: dict) -> np.ndarray:
    """Our reference ``r`` (18,) from a RotorPy flat-output dict.

    Missing derivatives (a trajectory without ``x_ddddot`` or ``yaw_ddot``) are taken as zero.
    """
    r = np.zeros(L.QR_N)
    r[L.QR_POS] = flat_output["x"]
    for key, sl in (("x_dot", L.QR_VEL), ("x_ddot", L.QR_ACC), ("x_dddot", L.QR_JERK),
                    ("x_ddddot", L.QR_SNAP)):
        if key in flat_output:
            r[sl] = flat_output[key]
    r[L.QR_YAW] = float(flat_output.get("yaw", 0.0))
    r[L.QR_YAW_RATE] = float(flat_output.get("yaw_dot", 0.0))
    r[L.QR_YAW_ACC] = float(flat_output.get("yaw_ddot", 0.0))
    return r


def state_to_x(state: dict, conversion: VehicleConversion) -> np.ndarray:
    """Our plant state ``x`` (17,) from a RotorPy state dict (rotor speeds reordered)."""
    x = np.empty(L.QX_N)
    x[:L.QY_N] = measurement_from_state(state)
    x[L.QX_ROTOR] = conversion.from_rotorpy(state["rotor_speeds"])
    return x


def x_to_state(x, conversion: VehicleConversion, wind=(0.0, 0.0, 0.0)) -> dict:
    """A RotorPy state dict from our plant state ``x`` (17,); ``wind`` (m/s, world) is passed on."""
    x = np.asarray(x, float)
    q = x[L.QX_QUAT]
    return {
        "x": x[L.QX_POS].copy(), "v": x[L.QX_VEL].copy(),
        "q": np.array([q[1], q[2], q[3], q[0]]), "w": x[L.QX_OMEGA].copy(),
        "wind": np.array(wind, float), "rotor_speeds": conversion.to_rotorpy(x[L.QX_ROTOR]),
    }


def state_from_flat(flat_output: dict, quad_params: dict, gravity: float = GRAVITY) -> dict:
    """The RotorPy state that is on a trajectory at one instant (differential flatness).

    Position and velocity from the flat outputs; attitude with body z along ``ẍ + g e3`` and
    heading ``yaw`` (our :func:`~blfquad.controllers.attitude.desired_attitude`); body rates from
    the jerk (Mellinger & Kumar 2011: ``h_ω = (j − (z_B·j) z_B) / ‖ẍ + g e3‖``,
    ``ω = (−h_ω·y_B, h_ω·x_B, ψ̇ e3·z_B)``); rotor speeds that carry the thrust
    ``m ‖ẍ + g e3‖`` with zero moment.  Starting there, a tracking controller begins with
    (nearly) zero error — what a BLF needs, since its bounds must hold from the first instant.

    Parameters
    ----------
    flat_output : dict
        RotorPy flat outputs at the start time.
    quad_params : dict
        RotorPy vehicle dictionary (mass, rotor constants, rotor order).
    gravity : float
        m/s².

    Returns
    -------
    dict
        RotorPy state: ``x, v, q ([i, j, k, w]), w, wind (zero), rotor_speeds``.
    """
    conv = convert_params(quad_params)
    r = reference_from_flat(flat_output)
    t = r[L.QR_ACC] + np.array([0.0, 0.0, gravity])
    Rd = np.empty((3, 3))
    tn = desired_attitude(t[0], t[1], t[2], r[L.QR_YAW], Rd)
    xb, yb, zb = Rd[:, 0], Rd[:, 1], Rd[:, 2]
    j = r[L.QR_JERK]
    h = (j - (zb @ j) * zb) / tn
    omega = np.array([-(h @ yb), h @ xb, r[L.QR_YAW_RATE] * zb[2]])
    eul = np.empty(3)
    rot_to_euler(Rd, eul)
    q = euler_to_quat_np(*eul)
    x = np.empty(L.QX_N)
    x[L.QX_POS] = r[L.QR_POS]
    x[L.QX_VEL] = r[L.QR_VEL]
    x[L.QX_QUAT] = q
    x[L.QX_OMEGA] = omega
    w, _ = RotorAllocator(conv.config).rotor_speeds((conv.config.total_mass() * tn, 0.0, 0.0, 0.0))
    x[L.QX_ROTOR] = w
    return x_to_state(x, conv)


# ---------------------------------------------------------------------------------------------
# our controllers as RotorPy controllers
# ---------------------------------------------------------------------------------------------
class RotorPyController:
    """Any blfquad quadrotor controller behind RotorPy's controller interface.

    Parameters
    ----------
    controller : Controller
        A quadrotor controller at the wrench level (RSB, SMC, geometric, ...).  Its own nominal
        model (``m̄``, ``J̄``) is untouched: choose it as you would for a real vehicle.
    quad_params : dict
        The RotorPy vehicle dictionary, for the wrench -> motor-speed allocation and the rotor
        order (as RotorPy's own controllers take it).

    Notes
    -----
    :meth:`update` returns both abstraction levels, so the dict serves ``Multirotor`` with
    ``control_abstraction="cmd_motor_speeds"`` or ``"cmd_ctbm"``:

    ``cmd_motor_speeds`` (4,) rad/s, RotorPy's rotor order, after our allocation clipped to the
    speed limits; ``cmd_motor_thrusts`` (4,) N of those speeds; ``cmd_thrust`` N and
    ``cmd_moment`` (3,) N·m, the controller's wrench (about the COM, body axes) as commanded;
    ``cmd_q`` (4,) and ``cmd_w`` (3,) are NaN (our :class:`Command` does not expose a desired
    attitude or rate; RotorPy only plots them); ``tracking_error`` (n_error,) is the error the
    controller's bounds refer to (``p − p_d`` in m, then attitude error in rad), which RotorPy's
    ``simulate`` stacks into ``control["tracking_error"]``.

    Successive calls keep the controller's memory (filters, integrators); :meth:`reset` forgets
    it before another run.  RotorPy flies on when a BLF's error leaves its bounds (where the law
    is undefined): :attr:`first_violation` records the first such instant, and
    :meth:`terminate` ends a RotorPy run there.

    Attributes
    ----------
    first_violation : BoundViolation or None
        First instant the tracking error left ``controller.error_bounds()``.

    Examples
    --------
    >>> import pytest; _ = pytest.importorskip("rotorpy")  # the optional extra (skip without it)
    >>> from rotorpy.vehicles.multirotor import Multirotor
    >>> from rotorpy.trajectories.hover_traj import HoverTraj
    >>> from rotorpy.environments import Environment
    >>> from blfquad import RSBController
    >>> from blfquad.adapters.rotorpy import RotorPyController, hummingbird_params
    >>> params = hummingbird_params()
    >>> ctrl = RotorPyController(RSBController(mass=0.5, inertia=(3.7e-3, 3.7e-3, 7e-3)), params)
    >>> x0 = {"x": [0, 0, 1.0], "v": [0, 0, 0], "q": [0, 0, 0, 1.0], "w": [0, 0, 0],
    ...       "wind": [0, 0, 0], "rotor_speeds": [469.2] * 4}
    >>> env = Environment(Multirotor(params, x0), ctrl, HoverTraj(x0=[0, 0, 1.0]))
    >>> result = env.run(t_final=2.0, terminate=ctrl.terminate)
    >>> ctrl.first_violation is None, bool(abs(result["control"]["tracking_error"]).max() < 0.05)
    (True, True)
    """

    def __init__(self, controller: Controller, quad_params: dict):
        if controller.plant_kind != "quadrotor" or controller.command_level != "wrench":
            raise ValueError(
                f"controller {controller.name!r} is a {controller.plant_kind} controller at level "
                f"{controller.command_level!r}; RotorPy needs a quadrotor wrench controller"
            )
        self.controller = controller
        self.conversion = convert_params(quad_params)
        self.allocator = RotorAllocator(self.conversion.config)
        lo, hi = controller.error_bounds()
        self.error_lower, self.error_upper = np.asarray(lo, float), np.asarray(hi, float)
        self.error_names = tuple(getattr(controller, "error_names", None)
                                 or (f"e[{i}]" for i in range(controller.n_error)))
        self.reset()

    def reset(self) -> None:
        """Forget the controller's memory and the recorded violation (start of a new run)."""
        self.controller.reset()
        self.first_violation: BoundViolation | None = None

    def update(self, t: float, state: dict, flat_output: dict) -> dict:
        """One command (RotorPy's controller interface; see the class notes for the keys).

        Parameters
        ----------
        t : float
            Time, s.
        state : dict
            RotorPy state: ``x`` m, ``v`` m/s, ``q`` ``[i, j, k, w]``, ``w`` rad/s.
        flat_output : dict
            RotorPy flat outputs: ``x`` and its derivatives up to ``x_ddddot``, ``yaw``,
            ``yaw_dot`` (and ``yaw_ddot`` if given).

        Returns
        -------
        dict
            RotorPy control dict (keys in the class notes).
        """
        # the violation is booked below (terminate), as the engine books it: compute on
        cmd = self.controller.update(t, measurement_from_state(state),
                                     reference_from_flat(flat_output), outside_bounds="compute")
        u, e = cmd.values, cmd.error
        if self.first_violation is None:
            out = (e <= self.error_lower) | (e >= self.error_upper) | np.isnan(e)
            if out.any():
                i = int(np.argmax(out))
                bound = self.error_upper[i] if e[i] >= 0 else self.error_lower[i]
                self.first_violation = BoundViolation(float(t), self.error_names[i], float(e[i]),
                                                      float(bound))
        w, _ = self.allocator.rotor_speeds(u)
        w_rp = self.conversion.to_rotorpy(w)
        return {
            "cmd_motor_speeds": w_rp,
            "cmd_motor_thrusts": self.conversion.config.motor_constant * w_rp ** 2,
            "cmd_thrust": float(u[L.QU_THRUST]),
            "cmd_moment": u[L.QU_MOMENT].copy(),
            "cmd_q": np.full(4, np.nan),
            "cmd_w": np.full(3, np.nan),
            "tracking_error": e.copy(),
        }

    def terminate(self, t: float, state: dict):
        """RotorPy ``terminate`` hook: stop a run once the error has left its bounds.

        Pass ``terminate=adapter.terminate`` to RotorPy's ``simulate`` (or ``Environment.run``)
        to end the flight where a BLF law stops being defined, as our engine does for laws with
        ``stop_on_violation``.  Returns None while inside the bounds, else the
        :class:`BoundViolation` (which, like RotorPy's ``ExitStatus``, has a ``value`` message).
        """
        return self.first_violation


@dataclass(frozen=True)
class BoundViolation:
    """The first time a controller's tracking error left its bounds in a RotorPy run.

    Attributes
    ----------
    time : float
        s.
    component : str
        Name of the error component (e.g. ``"theta"``).
    error : float
        Its value, m or rad (or m/s, rad/s for rate errors).
    bound : float
        The bound it crossed, same unit.
    """

    time: float
    component: str
    error: float
    bound: float

    @property
    def value(self) -> str:
        """Readable message (the attribute RotorPy prints for its exit statuses)."""
        return (f"Bound violated: {self.component} error {self.error:.4g} crossed its bound "
                f"{self.bound:.4g} at t = {self.time:.3f} s")


# ---------------------------------------------------------------------------------------------
# our plant as a RotorPy vehicle
# ---------------------------------------------------------------------------------------------
def _advance_py(deriv, post_step, x, w_cmd, pp, t, h, n, k1, k2, k3, k4, xt):
    # exactly the engine's physics step, n times: RK4, then the plant's projection
    for i in range(n):
        E.rk4_step(deriv, t + i * h, h, x, w_cmd, pp, k1, k2, k3, k4, xt)
        post_step(x, pp)


_V = types.float64[::1]
_ADVANCE_SIG = types.void(FunctionType(E.DERIV_SIG), FunctionType(E.POST_STEP_SIG), _V, _V, _V,
                          types.float64, types.float64, types.int64, _V, _V, _V, _V, _V)


@functools.cache
def _advance():
    # the plant's functions are passed as first-class functions, as to the engine, so that this
    # compiles once and Numba's disk cache serves later processes
    return njit(_ADVANCE_SIG, cache=True)(_advance_py)


class BlfquadMultirotor:
    """Our quadrotor plant behind RotorPy's vehicle interface (a drop-in for ``Multirotor``).

    RotorPy's ``simulate`` and ``Environment`` call ``step(state, control, t_step)`` with the
    command held over ``t_step`` (zero-order hold, as our engine does); this class integrates
    our Newton–Euler plant over that interval with the engine's fixed-step RK4 at
    ``physics_rate``.

    Parameters
    ----------
    quad_params : dict
        RotorPy vehicle dictionary, converted with :func:`convert_params`.
    initial_state : dict, optional
        RotorPy state dict (``x, v, q, w, wind, rotor_speeds``); default hover at the origin.
    control_abstraction : {"cmd_motor_speeds", "cmd_motor_thrusts", "cmd_ctbm"}
        Which key(s) of the control dict drive the rotors (the levels that need no RotorPy
        low-level controller).  ``cmd_ctbm`` is allocated with our :class:`RotorAllocator`
        (RotorPy's allocation for the same geometry, clipped to the speed limits).
    aero : bool, default True
        Our RotorS rotor drag with ``c_d = k_d`` (see :func:`convert_params`); False: no drag.
    physics_rate : int, default 1000
        RK4 steps per second, Hz; ``t_step`` must be a whole number of them.

    Notes
    -----
    Not carried over from ``Multirotor``: motor noise (``motor_noise_std``), ground contact
    (``enable_ground``), the aerodynamic terms listed in :data:`UNMODELLED_AERO`, and the
    low-level controllers behind ``cmd_ctbr``, ``cmd_ctatt``, ``cmd_vel`` and ``cmd_acc``.

    Attributes
    ----------
    plant : QuadrotorPlant
    conversion : VehicleConversion
    """

    def __init__(self, quad_params: dict, initial_state: dict | None = None,
                 control_abstraction: str = "cmd_motor_speeds", aero: bool = True,
                 physics_rate: int = 1000):
        if control_abstraction not in _VEHICLE_ABSTRACTIONS:
            raise ValueError(f"control_abstraction {control_abstraction!r} is not supported by "
                             f"our plant (supported: {_VEHICLE_ABSTRACTIONS})")
        if int(physics_rate) != physics_rate or physics_rate <= 0:
            raise ValueError(
                f"physics_rate must be a positive integer number of Hz, got {physics_rate}")
        self.conversion = convert_params(quad_params, aero=aero)
        self.plant = QuadrotorPlant(self.conversion.config)
        self.allocator = RotorAllocator(self.conversion.config)
        self.control_abstraction = control_abstraction
        self.physics_rate = int(physics_rate)
        self.aero = aero
        self._pp = self.plant.params()
        self._deriv = E.ensure_role(self.plant.deriv, "deriv")
        self._post_step = E.ensure_role(self.plant.post_step, "post_step")
        self._work = [np.empty(L.QX_N) for _ in range(5)]
        if initial_state is None:
            x0 = self.plant.hover_state()
            initial_state = x_to_state(x0, self.conversion)
        self.initial_state = initial_state

    def _rotor_command(self, control: dict) -> np.ndarray:
        """Rotor-speed command in our rotor order, rad/s (the plant clips it to its limits)."""
        if self.control_abstraction == "cmd_motor_speeds":
            return self.conversion.from_rotorpy(control["cmd_motor_speeds"])
        if self.control_abstraction == "cmd_motor_thrusts":
            f = (self.conversion.from_rotorpy(control["cmd_motor_thrusts"])
                 / self.conversion.config.motor_constant)
            return np.sign(f) * np.sqrt(np.abs(f))
        wrench = np.r_[float(control["cmd_thrust"]), np.asarray(control["cmd_moment"], float)]
        return self.allocator.rotor_speeds(wrench)[0]

    def _params(self, state: dict) -> np.ndarray:
        wind = np.asarray(state.get("wind", (0.0, 0.0, 0.0)), float)
        if np.any(wind != self._pp[L.QP_WIND]):
            self._pp = self._pp.copy()
            self._pp[L.QP_WIND] = wind
        return self._pp

    def step(self, state: dict, control: dict, t_step: float) -> dict:
        """Integrate ``t_step`` seconds under ``control`` held constant; return the new state.

        Parameters
        ----------
        state : dict
            RotorPy state dict; its ``wind`` (m/s, world) is the wind over the step.
        control : dict
            RotorPy control dict with the key(s) of ``control_abstraction``.
        t_step : float
            s, a whole number of physics steps.
        """
        n = int(round(t_step * self.physics_rate))
        if n < 1 or abs(n - t_step * self.physics_rate) > 1e-6 * n:
            raise ValueError(f"t_step {t_step} s is not a whole number of physics steps at "
                             f"{self.physics_rate} Hz")
        x = state_to_x(state, self.conversion)
        w_cmd = np.ascontiguousarray(self._rotor_command(control), float)
        _advance()(self._deriv, self._post_step, x, w_cmd, self._params(state), 0.0, t_step / n, n,
                   *self._work)
        return x_to_state(x, self.conversion, state.get("wind", (0.0, 0.0, 0.0)))

    def statedot(self, state: dict, control: dict, t_step: float) -> dict:
        """``{"vdot": (3,) m/s², "wdot": (3,) rad/s²}`` at ``state`` (RotorPy's IMU reads it)."""
        x = state_to_x(state, self.conversion)
        out = np.empty(L.QX_N)
        self.plant.deriv(0.0, x, np.ascontiguousarray(self._rotor_command(control), float),
                        self._params(state), out)
        return {"vdot": out[L.QX_VEL].copy(), "wdot": out[L.QX_OMEGA].copy()}


__all__ = [
    "ABSTRACTIONS", "BlfquadMultirotor", "BoundViolation", "RotorPyController", "UNMODELLED_AERO",
    "VehicleConversion", "convert_params", "hummingbird_params", "measurement_from_state",
    "reference_from_flat", "state_from_flat", "state_to_x", "x_to_state",
]
