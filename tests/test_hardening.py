"""Hardening (issue #13): bad input ends in one clean error, never a crash, hang or traceback."""

from __future__ import annotations

import numpy as np
import pytest

from blfquad.controllers import registry
from blfquad.controllers.blf import SymmetricBLF


# --- Controller.update validates before calling compiled code ----------------------------------
@pytest.fixture(scope="module")
def quad_controllers():
    from blfquad.studies import build_controller, load_mission

    m = load_mission("pipe", {})
    return {name: build_controller(m, name, {}) for name in registry.QUADROTOR_CONTROLLERS}


def _hover():
    y = np.zeros(13)
    y[6] = 1.0
    return y, np.zeros(18)


BAD_MEASUREMENTS = [
    ("short", [0.0] * 3, "shape"),
    ("long", np.ones(14), "shape"),
    ("2-D", np.zeros((13, 1)), "shape"),
    ("empty", [], "shape"),
    ("zero quaternion", np.zeros(13), "zero norm"),
    ("nan", np.full(13, np.nan), "finite"),
    ("inf", np.r_[np.inf, np.zeros(5), 1.0, np.zeros(6)], "finite"),
    ("object", np.array([object()] * 13), "dtype"),
    ("strings", ["a"] * 13, "dtype"),
]


@pytest.mark.parametrize("case,value,what", BAD_MEASUREMENTS, ids=[c[0] for c in BAD_MEASUREMENTS])
def test_update_refuses_a_bad_measurement(quad_controllers, case, value, what):
    _, r = _hover()
    for name, ctrl in quad_controllers.items():
        with pytest.raises(ValueError, match=what) as info:
            ctrl.update(0.0, value, r)
        assert "measurement" in str(info.value), name


@pytest.mark.parametrize("value", [np.zeros(3), np.zeros((18, 2)), [], np.full(18, np.inf)])
def test_update_refuses_a_bad_reference(quad_controllers, value):
    y, _ = _hover()
    for ctrl in quad_controllers.values():
        with pytest.raises(ValueError, match="reference"):
            ctrl.update(0.0, y, value)


def test_update_casts_float32_and_int_and_non_contiguous(quad_controllers):
    y, r = _hover()
    for ctrl in quad_controllers.values():
        ref = ctrl.update(0.0, y, r).values
        wide = np.zeros((13, 2))
        wide[:, 0] = y
        ctrl.reset()
        np.testing.assert_allclose(ctrl.update(0.0, y.astype(np.float32), r.astype(int)).values,
                                   ref)
        ctrl.reset()
        np.testing.assert_allclose(ctrl.update(0, wide[:, 0], r).values, ref)
        assert np.all(np.isfinite(ref))
        with pytest.raises(ValueError, match="t must be finite"):
            ctrl.update(float("nan"), y, r)


def test_update_euler_lagrange_lengths():
    ctrl = SymmetricBLF(kb=0.06)
    with pytest.raises(ValueError, match="shape"):
        ctrl.update(0.0, [0.0, 0.0], np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        ctrl.update(0.0, [0.0, np.nan, 0.0, 0.0], np.zeros(6))
