"""Every controller in blfquad honours the one controller interface."""

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.controllers.base import Command, Controller
from blfquad.controllers.blf import AsymmetricBLF, SymmetricBLF
from blfquad.controllers.c_law import FullStateBLFCController, RSBCController
from blfquad.controllers.cbf import CBFController
from blfquad.controllers.geometric import GeometricController
from blfquad.controllers.mpc import MPCController
from blfquad.controllers.open_loop import ConstantWrench
from blfquad.controllers.pid import ComputedTorquePID
from blfquad.controllers.robust import (
    BLFNominalController,
    FullStateBLFAdaptiveController,
    FullStateBLFController,
    FullStateBLFFunnelController,
    FullStateBLFNominalController,
    RSBAdaptiveController,
    RSBController,
    RSBFunnelController,
    SMCController,
)
from blfquad.controllers.saturation import FullStateBLFAWController, RSBAWController
from blfquad.envs.mission import HoldRotorSpeeds
from blfquad.models.manipulator import ManipulatorPlant
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.schedules import ExponentialSchedule
from blfquad.sim.engine import ensure_role

QUAD = QuadrotorPlant("pelican")
ARM = ManipulatorPlant()

CONTROLLERS = [
    GeometricController(), RSBController(), SMCController(), FullStateBLFController(),
    BLFNominalController(), FullStateBLFNominalController(),
    RSBAdaptiveController(), FullStateBLFAdaptiveController(),
    RSBFunnelController(position_schedule=ExponentialSchedule(2.0, 1.0)),
    FullStateBLFFunnelController(position_schedule=ExponentialSchedule(2.0, 1.0)),
    RSBAWController(), FullStateBLFAWController(), ConstantWrench(), HoldRotorSpeeds(),
    RSBCController(), FullStateBLFCController(),  # the C port (needs a C compiler)
    CBFController(),
    MPCController(),
    SymmetricBLF(kb=0.06), AsymmetricBLF(ka=0.06, kb=0.1), ComputedTorquePID(kp=500.0, kd=30.0),
]


def _all_subclasses(cls):
    out = set()
    for sub in cls.__subclasses__():
        out |= {sub} | _all_subclasses(sub)
    return out


def test_every_concrete_controller_is_checked_here():
    concrete = {c for c in _all_subclasses(Controller)
                if not getattr(c, "__abstractmethods__", None)
                and not c.__name__.startswith("_") and c.__module__.startswith("blfquad")
                # they need a Crazyflie firmware tree: test_crazyflie_firmware walks them
                and c.__module__ != "blfquad.adapters.crazyflie_firmware"}
    checked = {type(c) for c in CONTROLLERS}
    bases = {c for c in concrete if any(issubclass(k, c) and k is not c for k in checked)}
    assert concrete - bases <= checked, f"add to CONTROLLERS: {concrete - bases - checked}"


def _sample_io(ctrl):
    if ctrl.plant_kind == "quadrotor":
        y = QUAD.hover_state((0.01, -0.02, 1.0))[: L.QY_N]
        r = np.zeros(L.QR_N)
        r[2] = 1.0
    else:
        n = ARM.nx // 2
        y = np.r_[np.full(n, 0.01), np.zeros(n)]
        r = np.r_[np.zeros(n), np.ones(n), np.zeros(n)]
    return y, r


@pytest.mark.parametrize("ctrl", CONTROLLERS, ids=lambda c: type(c).__name__)
def test_controller_interface(ctrl):
    assert isinstance(ctrl.name, str) and ctrl.name
    assert ctrl.plant_kind in ("quadrotor", "euler_lagrange")
    assert ctrl.command_level in ("wrench", "joint_torque", "rotor_speeds")
    cp = ctrl.params()
    assert cp.ndim == 1 and cp.dtype == np.float64 and cp.flags.c_contiguous
    mem = ctrl.initial_memory()
    assert mem.ndim == 1 and mem.dtype == np.float64
    lo, hi = ctrl.error_bounds()
    assert lo.shape == hi.shape == (ctrl.n_error,)
    assert np.all(lo < 0) and np.all(hi > 0)
    assert len(getattr(ctrl, "error_names", [None] * ctrl.n_error)) == ctrl.n_error
    ensure_role(ctrl.step_fn, "ctrl")  # compiles for the engine's exact signature
    y, r = _sample_io(ctrl)
    ctrl.reset()
    cmd = ctrl.update(0.0, y, r)
    assert isinstance(cmd, Command) and cmd.level == ctrl.command_level
    assert cmd.values.shape == (ctrl.n_command,) and np.all(np.isfinite(cmd.values))
    assert cmd.error.shape == (ctrl.n_error,) and np.all(np.isfinite(cmd.error))
    ctrl.reset()
    again = ctrl.update(0.0, y, r)  # the same input after reset gives the same command
    np.testing.assert_array_equal(again.values, cmd.values)


@pytest.mark.parametrize("cls, kwargs", [
    (GeometricController, dict(position_gain=(4, 4, -1))),
    (RSBController, dict(E_q=1.5)),
    (SMCController, dict(eps_p=0.0)),
])
def test_bad_gains_raise_naming_the_field(cls, kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        cls(**kwargs)
