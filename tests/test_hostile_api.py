"""The Python API refuses nonsense with one ``ValueError`` or ``TypeError`` naming the argument
(issue #27, items 5-7): every exported controller's ``update``, the plant, ``simulate``'s
arguments and events, the size checks, the bound vectors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.controllers import registry
from blfquad.controllers.base import OutsideBoundsWarning, three_numbers
from blfquad.controllers.blf import AsymmetricBLF, SymmetricBLF
from blfquad.controllers.robust import RSBController
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.quadrotor import HoverReference
from blfquad.sim.simulate import Event, simulate


def _hover():
    y = np.zeros(L.QY_N)
    y[L.QX_POS] = (0.0, 0.0, 1.0)
    y[L.QX_QUAT] = (1.0, 0.0, 0.0, 0.0)
    return y, HoverReference((0.0, 0.0, 1.0)).evaluate(0.0)


@pytest.fixture(scope="module")
def quad_controllers():
    """Every registered quadrotor controller that needs no extra and no firmware tree."""
    out = {}
    for name, cls in registry.QUADROTOR_CONTROLLERS.items():
        if name.startswith("cf-") or name.endswith("-c"):
            continue  # the firmware's laws and the C laws need a tree or a compiler
        try:
            out[name] = cls()
        except Exception:  # noqa: BLE001 - a controller that cannot be built bare is skipped
            continue
    assert len(out) >= 10
    return out


@pytest.mark.parametrize("bad", [np.zeros(13, bool), np.zeros(13, complex),
                                 np.array([None] * 13), "y" * 13, [[1.0]] * 13])
def test_every_controller_refuses_a_measurement_that_is_not_real(quad_controllers, bad):
    _, r = _hover()
    for ctrl in quad_controllers.values():
        ctrl.reset()
        with pytest.raises((TypeError, ValueError), match="measurement"):
            ctrl.update(0.0, bad, r)


@pytest.mark.parametrize("cls, args", [(SymmetricBLF, (0.1,)), (AsymmetricBLF, (0.1, 0.2))])
@pytest.mark.parametrize("bad", [np.zeros(4, complex), np.array([None] * 4),
                                 np.zeros(4, bool)])
def test_the_n_dof_blf_refuses_non_real_measurements(cls, args, bad):
    with pytest.raises(ValueError, match="measurement must be .* got dtype"):
        cls(*args).update(0.0, bad, np.zeros(6))


def test_every_blf_law_refuses_an_error_outside_its_bounds(quad_controllers):
    """A law undefined outside its bounds (where the engine ends its flight) says so: a
    warning naming the component by default, an error if asked, silence only if asked."""
    y, r = _hover()
    y[0] = 5.0  # 5 m off against bounds of tenths of a metre
    bounded = {n: c for n, c in quad_controllers.items() if c.stop_on_violation}
    assert {"rsb", "fsblf", "blf-nominal"} <= set(bounded)
    for ctrl in bounded.values():
        ctrl.reset()
        with pytest.warns(OutsideBoundsWarning, match="error x = 5 is outside its bounds"):
            ctrl.update(0.0, y, r)
        ctrl.reset()
        with pytest.raises(ValueError, match="outside its bounds"):
            ctrl.update(0.0, y, r, outside_bounds="raise")
        ctrl.reset()
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert ctrl.update(0.0, y, r, outside_bounds="compute").values.shape == (4,)
    for name, ctrl in quad_controllers.items():  # the others: no bound to be outside of
        if not ctrl.stop_on_violation:
            ctrl.reset()
            with warnings.catch_warnings():
                warnings.simplefilter("error", OutsideBoundsWarning)
                try:
                    cmd = ctrl.update(0.0, y, r, outside_bounds="raise")
                except ValueError as err:  # no solution (the safety filter far outside)
                    assert "not finite" in str(err), (name, err)
                else:
                    assert np.all(np.isfinite(cmd.values)), name


def test_an_overflowing_measurement_gives_an_error_not_a_silent_nan(quad_controllers):
    """``y[0] = 1e300``: a law refuses naming the measurement, returns a finite command, or (a
    BLF law, far beyond its bounds) warns that it is undefined there; never a silent NaN
    command or a ZeroDivisionError."""
    y, r = _hover()
    y[0] = 1e300
    for name, ctrl in quad_controllers.items():
        ctrl.reset()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                cmd = ctrl.update(0.0, y, r)
            except ValueError as err:
                assert "measurement" in str(err), (name, err)
                continue
        said = any(issubclass(w.category, OutsideBoundsWarning) for w in caught)
        assert said or np.all(np.isfinite(cmd.values)), name
        if ctrl.stop_on_violation:  # 1e300 m off: far beyond its bounds
            assert said, name


@pytest.mark.parametrize("value", [(0.3,), (0.3, 0.3), [[0.3] * 3], "0.3", True, 0.3j, None])
def test_a_bound_vector_is_one_number_or_three(value):
    with pytest.raises((TypeError, ValueError), match="position_bound"):
        RSBController(position_bound=value)
    np.testing.assert_array_equal(three_numbers(0.3, "k"), [0.3] * 3)  # one number: every axis


@pytest.mark.parametrize("value", [(0.1, 0.2, 0.3), (0.0, 1.0, 2.0), (np.float64(0.5), 1.0, 2.0)])
def test_a_records_own_three_floats_pass_as_any_three_numbers_do(value):
    """The tuple of 3 floats a gain record holds takes a shorter path; the same numbers as
    through the general one, and the same refusals."""
    zero_ok = 0.0 in value
    got = three_numbers(value, "k", zero_ok=zero_ok)
    assert got.dtype == float and got.shape == (3,)
    np.testing.assert_array_equal(got, three_numbers(list(value), "k", zero_ok=zero_ok))
    if zero_ok:
        with pytest.raises(ValueError, match="k must be 3 numbers > 0"):
            three_numbers(value, "k")
    for bad in ((0.1, -0.2, 0.3), (0.1, float("nan"), 0.3), (0.1, float("inf"), 0.3)):
        with pytest.raises(ValueError, match=r"k must be 3 numbers >= 0, got \(0.1"):
            three_numbers(bad, "k", zero_ok=True)
    with pytest.raises(TypeError, match="k must be a number or 3 numbers"):
        three_numbers((0.1, True, "0.3"), "k")


@pytest.mark.parametrize("config", [5, None, 1.5, object(), ["pelican"]])
def test_the_plant_names_a_wrong_config(config):
    with pytest.raises(TypeError, match="config"):
        QuadrotorPlant(config)


def _fly(**kw):
    plant = QuadrotorPlant("pelican")
    args = dict(plant=plant, controller=RSBController(), reference=HoverReference((0, 0, 1)),
                x0=plant.hover_state((0, 0, 1)), duration=0.1)
    args.update(kw)
    return simulate(**args)


@pytest.mark.parametrize("kw, error, what", [
    (dict(duration="10"), TypeError, "duration"), (dict(duration=None), TypeError, "duration"),
    (dict(physics_rate="1000"), TypeError, "physics_rate"),
    (dict(control_rate=[500]), TypeError, "control_rate"),
    (dict(duration=1e9), ValueError, "duration"),
    (dict(duration=1.0, physics_rate=10**12, control_rate=500), ValueError, "physics"),
])
def test_simulate_names_a_bad_argument_before_any_work(kw, error, what):
    with pytest.raises(error, match=what):
        _fly(**kw)


def test_a_zero_quaternion_start_is_refused(capfd):
    plant = QuadrotorPlant("pelican")
    x0 = plant.hover_state((0, 0, 1))
    x0[L.QX_QUAT] = 0.0
    with pytest.raises(ValueError, match="quaternion"):
        _fly(x0=x0)
    assert "Exception ignored" not in capfd.readouterr().err


@pytest.mark.parametrize("apply", [lambda c: None, lambda c: 1.0, lambda c: "pelican"])
def test_an_event_that_returns_no_config_is_named(apply):
    with pytest.raises(TypeError, match="event 'broken'"):
        _fly(events=[Event(0.05, apply, "broken")])
