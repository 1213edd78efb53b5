"""Tray campaigns (payload, wind, gusts, start errors over the chapter-4 mission file) and start
errors sampled in the robust laws' own attitude-error coordinates (issue #23).

No test flies: each checks what a run is built with (its mission, payloads, events, x0) or what
the campaign check refuses.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.campaigns.flight import Flyer
from blfquad.campaigns.parameters import run_overrides
from blfquad.campaigns.spec import load_campaign
from blfquad.config import ConfigError
from blfquad.rotations import quat_to_euler_np


def fixed(value: float) -> dict:
    return {"dist": "fixed", "value": float(value)}


# --- (2) yaw starts in the law's own error coordinates ------------------------------------------
def _pipe(controllers, dyaw, half=None, **vary):
    overrides = {} if half is None else {"gains": {c: {"attitude_error_half": half}
                                                   for c in controllers}}
    # the printed gains (c = 1 unless ``half`` says otherwise): the rule is about the form
    return load_campaign("pipe", changes={"controllers": controllers, "runs": 2,
                                          "reading": "thesis"},
                         vary={"start.dyaw": dyaw, **vary}, overrides=overrides)


@pytest.mark.parametrize("half, c", [(False, 1.0), (True, 0.5)])
def test_the_yaw_start_domain_is_where_2c_sin_dyaw_is_inside_the_bound(half, c):
    camp = _pipe(["rsb"], fixed(0.0), half)
    k = float(camp.mission.spec.bounds.attitude[2])  # 0.25 rad on the pipe
    p = camp.parameter("start.dyaw", "start.dyaw", [])
    # the pipe starts on its reference's yaw: the domain is symmetric
    assert p.low == pytest.approx(-math.asin(k / (2 * c)), abs=1e-12)
    assert p.high == pytest.approx(math.asin(k / (2 * c)), abs=1e-12)
    assert p.low_open and p.high_open
    # roll and pitch follow the same rule with their own bounds
    kr = float(camp.mission.spec.bounds.attitude[0])
    assert camp.parameter("start.droll", "start.droll", []).high == pytest.approx(
        math.asin(kr / (2 * c)), abs=1e-12)


def test_the_narrowest_robust_law_sets_the_domain_and_others_keep_the_angle_rule():
    k = 0.25
    # geometric alone: |dyaw| < k as an angle (its own error is sin dyaw, inside anyway)
    assert _pipe(["geometric"], fixed(0.0)).parameter(
        "start.dyaw", "", []).high == pytest.approx(k)
    mixed = load_campaign("pipe", changes={"controllers": ["geometric", "rsb"], "runs": 2,
                                           "reading": "thesis"},
                          vary={"start.dyaw": fixed(0.0)})
    assert mixed.parameter("start.dyaw", "", []).high == pytest.approx(math.asin(k / 2))


def test_a_yaw_start_inside_k_but_outside_the_laws_bound_is_refused_naming_it():
    edge = math.asin(0.25 / 2)  # 0.1253 rad: z_q3 = 2 sin(edge) = k_q3 exactly
    _pipe(["rsb"], fixed(0.999 * edge))  # strictly inside: accepted
    for value in (edge, 0.2):  # at the edge, and inside k = 0.25 rad as an angle
        with pytest.raises(ConfigError, match=r"vary\.start\.dyaw: values in \[0\.(1253|2)"):
            _pipe(["rsb"], fixed(value))
    # the Mellinger form c = 1/2 admits 0.2 rad (2 * 0.5 * sin 0.2 = 0.199 < 0.25)
    _pipe(["rsb"], fixed(0.2), half=True)


def test_a_run_sampled_at_the_edge_is_refused_at_flight_time_naming_the_parameter():
    camp = _pipe(["rsb"], fixed(0.1))
    edge = math.asin(0.25 / 2)
    unchecked = camp.with_changes(vary={"start.dyaw": fixed(edge)})  # no campaign check
    with pytest.raises(RuntimeError, match=r"start\.dyaw = 0\.1253\d* rad gives the start "
                                           r"error \+0\.1253.*c = 1 for rsb"):
        Flyer(unchecked).setup(unchecked.seed_of(0), run=0)


# --- (1) tray campaigns ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def tray():
    vary = {"payload.mass_scale": fixed(1.3), "wind.speed": fixed(0.8),
            "wind.direction": fixed(math.pi / 2), "gust.start": fixed(10.0),
            "gust.duration": fixed(2.0), "gust.speed": fixed(0.5), "gust.direction": fixed(0.0),
            "start.dx": fixed(0.008), "start.dy": fixed(-0.004), "start.dz": fixed(0.02),
            "start.dyaw": fixed(0.02)}
    camp = load_campaign("tray", changes={"controllers": ["smc"], "runs": 2}, vary=vary)
    flyer = Flyer(camp)
    setup = flyer.setup(camp.seed_of(0), run=0)
    return camp, flyer, setup


def test_a_tray_run_carries_the_scaled_payload(tray):
    camp, _, setup = tray
    base = camp.mission.payload  # the mission file's 0.3 kg
    (p,) = setup.payloads
    assert p.mass == pytest.approx(1.3 * base.mass)
    assert np.allclose(p.inertia, 1.3 * np.asarray(base.inertia))
    assert tuple(p.com) == tuple(base.com)
    assert setup.mission.payload.mass == pytest.approx(1.3 * base.mass)
    # the vehicle flies with it attached from the start
    assert setup.mission.vehicle.total_mass() == pytest.approx(
        camp.mission.vehicle.total_mass() + 0.3 * base.mass)


def test_a_tray_runs_wind_and_gust_reach_the_vehicle_and_its_events(tray):
    _, flyer, setup = tray
    mean = np.array([0.0, 0.8, 0.0])  # 0.8 m/s towards +y
    assert np.allclose(setup.wind_mean, mean, atol=1e-12)
    _, kw = flyer.build("smc", setup)
    assert np.allclose(kw["plant"].config.wind, mean, atol=1e-12)
    gusts = sorted((e for e in kw["events"] if e.kind == "gust"), key=lambda e: e.time)
    assert [e.time for e in gusts] == [10.0, 12.0]
    cfg = setup.mission.vehicle
    assert np.allclose(gusts[0].apply(cfg).wind, mean + [0.5, 0.0, 0.0], atol=1e-12)
    assert np.allclose(gusts[1].apply(cfg).wind, mean, atol=1e-12)
    # the file's pushes and the drop stay
    assert {e.kind for e in kw["events"]} >= {"push", "drop", "gust"}


def test_a_tray_runs_start_errors_reach_x0(tray):
    _, flyer, setup = tray
    _, kw = flyer.build("smc", setup)
    r0 = setup.mission.reference.evaluate(0.0)
    x0 = kw["x0"]
    assert np.allclose(x0[L.QX_POS] - r0[L.QR_POS], [0.008, -0.004, 0.02], atol=1e-12)
    assert quat_to_euler_np(x0[L.QX_QUAT])[2] == pytest.approx(0.02, abs=1e-12)
    assert np.allclose(x0[L.QX_VEL], 0.0)


def test_a_tray_start_the_position_loop_would_tilt_out_of_its_bound_is_refused():
    """5 cm horizontal: taken at once (no engage) the position loop asks for ~0.39 rad of tilt
    at t = 0 (bound 0.174) and the start is refused; with the mission's engage the law starts
    on the measured state and the same start is flown."""
    vary = {"start.dx": {"dist": "uniform", "low": -0.05, "high": 0.05}}
    with pytest.raises(ConfigError, match=r"the start .*start\.dx.* gives smc's error "
                                          r"(phi|theta) = .* outside its bound"):
        load_campaign("tray", changes={"controllers": ["smc"], "runs": 2, "reading": "thesis"},
                      vary=vary, overrides={"engage": {"time": 0.0}})
    load_campaign("tray", changes={"controllers": ["smc"], "runs": 2, "reading": "thesis"},
                  vary=vary)


def test_a_tray_gust_needs_all_its_fields_and_run_overrides_need_the_mission():
    with pytest.raises(ConfigError, match=r"vary\.gust\.speed: the scenario has no gust.*"
                                          r"gust\.start"):
        load_campaign("tray", changes={"controllers": ["smc"], "runs": 2},
                      vary={"gust.speed": fixed(1.0)})
    with pytest.raises(ValueError, match=r"payload\.mass_scale"):
        run_overrides({"payload.mass_scale": 1.1}, 0)
