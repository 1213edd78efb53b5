"""The design rule's noise condition on a waypoint mission's ``[sensor]`` white noise (issue #25).

The condition (``studies.design.noise_rows``) is the same model for every mission:
``controllers.design.noise_response`` on the loop model of the mission's fast loop, with the
noise the mission's own sensor carries (a state sensor: ``StateNoise``; the tray's onboard
stack: ``OnboardNoise``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from blfquad.config import merge
from blfquad.controllers import design as D
from blfquad.sensors.state import QuadrotorSensor
from blfquad.studies import load_mission
from blfquad.studies.controllers import build_controller
from blfquad.studies.design import MODE_NAMES, mission_noise, noise_rows

# the pipe's designed rsb (`blfquad design pipe --write`, at this commit): a loop the model
# predicts stable, so that the noise has a stationary response (the printed ε_p is not)
PIPE = {"nominal": {"mass": 1.345, "inertia": [0.01364, 0.01361, 0.02308]},
        "gains": {"rsb": {"attitude_error_half": True, "eps_p": 1.5061117015656271, "eps_q": 1.0,
                          "lambda1_p": [0.1, 0.1, 0.1], "lambda2_p": [6.0, 6.0, 7.56]}}}


def _rows(name: str, overrides: dict, law: str, masses=None) -> list[dict]:
    m = load_mission(name, overrides)
    c = build_controller(m, law)
    if masses is None:
        masses = [m.payload_phases()[0][2].total_mass()]
    return noise_rows(m, c.gains, MODE_NAMES[int(c.mode)], masses)


def _by(rows: list[dict]) -> dict:
    return {(r["loop"], r["error"]): r for r in rows}


def test_condition_appears_for_a_waypoint_sensor_with_noise():
    """Position noise alone on the pipe: rows for the x, z and yaw loops, finite; the noise
    reaches the attitude error (through θ_d = ν/g) but not yaw (decoupled at hover)."""
    rows = _by(_rows("pipe", merge(PIPE, {"sensor": {"std_position": 2e-3}}), "rsb"))
    assert {k[0] for k in rows} == {"x", "z", "yaw"}
    assert all(np.isfinite(r["sigma"]) for r in rows.values())
    # the law's position error is computed from the measured position: it carries the noise
    assert rows[("x", "z_p")]["sigma"] == pytest.approx(2e-3, rel=0.2)
    assert rows[("z", "z")]["sigma"] == pytest.approx(2e-3, rel=0.2)
    assert rows[("x", "z_q")]["sigma"] > 0.0
    assert rows[("yaw", "z_q")]["sigma"] == 0.0 and rows[("yaw", "z_2q")]["sigma"] == 0.0
    assert rows[("yaw", "z_q")]["exceedances"] == 0.0
    # attitude noise does reach yaw: the law's z_q = 2c ψ_measured, c = 1/2 here
    yaw = _by(_rows("pipe", merge(PIPE, {"sensor": {"std_attitude": 2e-3}}), "rsb"))
    assert yaw[("yaw", "z_q")]["sigma"] == pytest.approx(2e-3, rel=0.2)


def test_condition_absent_without_noise():
    """No [sensor] (perfect state feedback), or a [sensor] of zeros at its own rate: no rows."""
    m = load_mission("pipe", PIPE)
    assert m.sensor() is None and mission_noise(m) is None
    assert _rows("pipe", PIPE, "rsb") == []
    quiet = merge(PIPE, {"rates": {"sensor": 250}, "sensor": {"std_position": 0.0}})
    assert mission_noise(load_mission("pipe", quiet)) is None
    assert _rows("pipe", quiet, "rsb") == []


def test_the_rms_is_linear_in_the_noise():
    """Every std × 2: every RMS × 2 and every crossing rate unchanged (a linear model)."""
    nz = {"std_position": 1e-3, "std_velocity": 5e-3, "std_attitude": 1e-3, "std_rate": 5e-3}
    a = _by(_rows("pipe", merge(PIPE, {"sensor": nz}), "rsb"))
    b = _by(_rows("pipe", merge(PIPE, {"sensor": {k: 2 * v for k, v in nz.items()}}), "rsb"))
    for k, r in a.items():
        assert b[k]["sigma"] == pytest.approx(2 * r["sigma"], rel=1e-9), k


def test_state_noise_from_the_sensor():
    """The sensor's own std per channel and rate (default: the control rate); bad values name the
    field."""
    s = QuadrotorSensor(rate=250, std_position=1e-3, std_velocity=2e-3, std_attitude=3e-3,
                        std_rate=4e-3)
    nz = D.StateNoise.of(s, 500)
    assert (nz.sensor_rate, nz.std_position, nz.std_velocity, nz.std_attitude, nz.std_rate) == (
        250, 1e-3, 2e-3, 3e-3, 4e-3)
    assert D.StateNoise.of(QuadrotorSensor(std_position=1e-3), 500).sensor_rate == 500
    with pytest.raises(ValueError, match="std_velocity"):
        D.StateNoise(500, std_velocity=-1.0)
    with pytest.raises(ValueError, match="sensor_rate"):
        D.StateNoise(0)


def test_a_slower_sensor_is_modelled_at_its_rate():
    """The same per-sample noise at 250 Hz instead of 500 Hz: each sample is held two control
    periods, so the law's position error changes half as often — its crossing rate falls."""
    fast = _by(_rows("pipe", merge(PIPE, {"sensor": {"std_position": 1e-3}}), "rsb"))
    slow = _by(_rows("pipe", merge(PIPE, {"rates": {"sensor": 250},
                                          "sensor": {"std_position": 1e-3}}), "rsb"))
    assert slow[("x", "z_p")]["sigma"] == pytest.approx(1e-3, rel=0.2)
    assert 0.3 < slow[("x", "z_p")]["sigma"] / fast[("x", "z_p")]["sigma"] < 3.0
    # held white samples: the law's position error changes at the sensor ticks only
    m = load_mission("pipe", PIPE)
    lm = D.loop_model(m.vehicle, build_controller(m, "rsb").gains, "rsb", 1.055, "x", 500)
    r1 = D.noise_response(lm, 500, D.StateNoise(500, std_position=1e-3))
    r2 = D.noise_response(lm, 500, D.StateNoise(250, std_position=1e-3))
    assert r2.rms_step[0] < r1.rms_step[0]


# the tray's rows at its designed fsblf (`blfquad design tray`, this commit) at 1.43 kg, as the
# onboard model gave them before the waypoint noise was added (docs/design.md: σ = 0.532 rad/s
# on z_2q, 3.1e-9 exceedances per flight)
TRAY = {"nominal": {"mass": 1.5658, "inertia": [0.01582, 0.01582, 0.02807]},
        "gains": {"fsblf": {"attitude_error_half": True, "eps_p": 1.7994194043847322,
                            "eps_q": 1.0, "lambda1_p": [0.5, 0.5, 0.25],
                            "lambda2_p": [3.1086377832517726, 3.1086377832517726, 0.777]}}}
TRAY_ROWS = {("x", "z_p"): (0.000608206018270605, 0.0),
             ("x", "z_2p"): (0.008677749654085104, 0.0),
             ("x", "z_q"): (0.017786510690297096, 3.509484154122313e-18),
             ("x", "z_2q"): (0.5316987531460782, 3.0900564767618232e-09),
             ("z", "z"): (0.0002421244128871343, 0.0),
             ("z", "z_2"): (0.0008996670533397184, 0.0)}


def test_the_tray_rows_are_unchanged():
    rows = _by(_rows("tray", TRAY, "fsblf", [1.43]))
    assert set(rows) == set(TRAY_ROWS)
    for k, (sigma, exits) in TRAY_ROWS.items():
        assert rows[k]["sigma"] == pytest.approx(sigma, rel=1e-9), k
        assert rows[k]["exceedances"] == pytest.approx(exits, rel=1e-6, abs=1e-300), k
        assert math.isfinite(rows[k]["headroom"])


def test_the_predicted_rms_agrees_with_hover_flights():
    """The pipe's hover (its first 3 s, no wind), designed rsb, 1.055 kg: three seeds flown with
    all four noises and without; the noise part of each monitored error (noisy − noiseless,
    same seed) over [1, 3] s against the model's σ, within 25 % (measured: 0.87–1.02)."""
    from blfquad.sim.simulate import simulate_many
    from blfquad.studies.flights import flight_kwargs

    hover = merge(PIPE, {"duration": 3.0, "rates": {"record": 500},
                         "wind": {"mean": [0.0, 0.0, 0.0], "gusts": []}})
    nz = {"sensor": {"std_position": 2e-3, "std_velocity": 1e-2, "std_attitude": 2e-3,
                     "std_rate": 1e-2}}
    kws = []
    for seed in (1, 2, 3):
        for extra in ({}, nz):
            m = load_mission("pipe", merge(merge(hover, extra), {"seed": seed}))
            kws.append(flight_kwargs(m, build_controller(m, "rsb")))
    res = simulate_many(kws, workers=1)
    assert all(r.outcome.kind.value == "completed" for r in res)
    rows = _by(_rows("pipe", merge(hover, nz), "rsb", [1.055]))
    cols = {("x", "z_p"): 0, ("x", "z_q"): 4, ("z", "z"): 2, ("yaw", "z_q"): 5}  # e: x y z φ θ ψ
    for key, c in cols.items():
        flown = np.mean([np.std(n.e[q.t >= 1.0, c] - q.e[q.t >= 1.0, c])
                         for q, n in zip(res[0::2], res[1::2])])
        assert rows[key]["sigma"] == pytest.approx(flown, rel=0.25), (key, flown)
