"""Dryden turbulence (issue #26): the generated velocities have the Dryden spectra and variances
of MIL-F-8785C, are reproducible from a seed, and act on the plant exactly as a mean wind of the
same instantaneous value does."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from blfquad import layout as L
from blfquad.models.quadrotor import QuadrotorPlant, quadrotor_deriv
from blfquad.models.turbulence import (
    FOOT,
    INTENSITIES,
    KNOT,
    MIN_AIRSPEED,
    Dryden,
    append_turbulence,
    carry_turbulence,
    turbulence_at,
    turbulence_rng,
)

signal = pytest.importorskip("scipy.signal")

#: two settings: a slow field at low height (hover-like) and a faster one higher up
CASES = [Dryden(w20=10.0, altitude=5.0, airspeed=4.0, heading=0.0),
         Dryden(w20=INTENSITIES["moderate"], altitude=30.0, airspeed=12.0, heading=0.0)]


def _uvw(d: Dryden, table: np.ndarray) -> np.ndarray:
    """The table rotated back from the world into the turbulence's (u, v, w) axes."""
    c, s = math.cos(d.heading), math.sin(d.heading)
    return np.c_[c * table[:, 0] + s * table[:, 1], -s * table[:, 0] + c * table[:, 1],
                 table[:, 2]]


def test_handbook_scales_and_intensities():
    # MIL-F-8785C: sigma_w = 0.1 W20; at 1000 ft the horizontal and vertical scales and
    # intensities meet (0.177 + 0.000823 * 1000 = 1)
    top = Dryden(w20=INTENSITIES["severe"], altitude=1000 * FOOT, airspeed=20.0)
    lu, lv, lw = top.lengths
    su, sv, sw = top.sigma
    assert math.isclose(lu, 1000 * FOOT) and math.isclose(lw, 1000 * FOOT) and lu == lv
    assert math.isclose(su, sw) and su == sv and math.isclose(sw, 0.1 * 45 * KNOT)
    # the named levels are W20 = 15, 30, 45 knots
    levels = ("light", "moderate", "severe")
    assert [round(INTENSITIES[k] / KNOT, 9) for k in levels] == [15, 30, 45]
    # near the ground the horizontal scale is much longer than L_w = h and sigma_u > sigma_w
    low = Dryden(w20=10.0, altitude=10 * FOOT, airspeed=1.0)
    assert math.isclose(low.lengths[2], 10 * FOOT)
    assert math.isclose(low.lengths[0], 10 * FOOT / (0.177 + 0.00823) ** 1.2)
    assert math.isclose(low.sigma[0] / low.sigma[2], 1 / (0.177 + 0.00823) ** 0.4)
    # below 10 ft the scales are those of 10 ft; hover is advected at the floor speed
    assert Dryden(w20=10.0, altitude=1.0, airspeed=0.0).lengths == low.lengths
    assert Dryden(w20=10.0, altitude=1.0, airspeed=0.0).speed == MIN_AIRSPEED
    # the table's rate: >= 20 samples per shortest time constant L_w / V
    for d in CASES:
        assert d.rate * min(d.time_constants) >= 20 - 1e-9 > (d.rate - 1) * min(d.time_constants)


@pytest.mark.parametrize("bad", [dict(w20=-1.0), dict(altitude=0.0), dict(altitude=400.0),
                                 dict(airspeed=math.nan), dict(heading=math.inf)])
def test_bad_parameters_name_the_field(bad):
    args = dict(w20=5.0, altitude=2.0, airspeed=1.0) | bad
    with pytest.raises(ValueError, match=f"Dryden.{next(iter(bad))}"):
        Dryden(**args)
    with pytest.raises(ValueError, match="intensity"):
        Dryden.of_intensity("strong", 2.0, 1.0)


#: record length (rows) and Welch segment for the spectral and variance tests
N_REC = 2**20
N_SEG = 2**13


@pytest.mark.parametrize("d", CASES, ids=["low-slow", "moderate-30m"])
def test_psd_matches_the_dryden_spectra(d):
    """Welch estimate of 2^20 rows (255 Hann segments of 2^13, 50 % overlap) against the Dryden
    PSD over [4 bins, rate / 10]: the log-averaged ratio within 10 % per axis and no band point
    off by more than a factor 1.5 (a bin's relative standard error is about 1/sqrt(128): 9 %,
    so 1.5 is about 5 of them; aliasing adds under 3 % at rate / 10)."""
    uvw = _uvw(d, d.table(turbulence_rng(7), (N_REC - 2) / d.rate))
    f, p = signal.welch(uvw, fs=d.rate, nperseg=N_SEG, axis=0)
    band = (f >= 4 * d.rate / N_SEG) & (f <= d.rate / 10)
    want = d.psd(f[band])
    ratio = p[band] / want
    log_mean = np.exp(np.mean(np.log(ratio), axis=0))
    assert np.all(np.abs(log_mean - 1) < 0.10), log_mean
    assert np.all((ratio > 1 / 1.5) & (ratio < 1.5)), (ratio.min(0), ratio.max(0))


def _dryden_rho(k, tau, axis):
    """Autocorrelation of the Dryden processes at lag k Δ (Δ / T = tau): e^{-x} for u,
    (1 - x/2) e^{-x} for v and w."""
    x = k * tau
    return np.exp(-x) if axis == 0 else (1 - x / 2) * np.exp(-x)


@pytest.mark.parametrize("d", CASES, ids=["low-slow", "moderate-30m"])
def test_variance_matches_sigma_squared(d):
    """The sample variance of 2^20 rows is sigma^2 within 4 standard errors, the standard error
    of a Gaussian process's variance being sigma^2 sqrt((2/N) sum_k rho(k)^2) with the
    continuous Dryden autocorrelation rho."""
    uvw = _uvw(d, d.table(turbulence_rng(11), (N_REC - 2) / d.rate))
    n = uvw.shape[0]
    k = np.arange(-20000, 20001)
    for axis in range(3):
        s2 = d.sigma[axis] ** 2
        tau = 1.0 / (d.rate * d.time_constants[axis])
        se = s2 * math.sqrt(2.0 / n * np.sum(_dryden_rho(np.abs(k), tau, axis) ** 2))
        got = float(np.mean(uvw[:, axis] ** 2))  # zero-mean process
        assert abs(got - s2) < 4 * se, (axis, got, s2, se)
        assert se < 0.05 * s2  # the record is long enough for the test to mean something


def test_filters_are_exact_discretisations():
    """The discrete filters reproduce the continuous autocorrelation at lags of the table (the
    exact discretisation: not an Euler step) and are stationary from their first row."""
    d = CASES[0]
    m = d.discretisation()
    tau = 1.0 / (d.rate * d.time_constants[0])
    assert math.isclose(m["u"][0], math.exp(-tau))
    for name, axis in (("v", 1), ("w", 2)):
        phi, P, C = m[name + "_Phi"], m[name + "_P"], m[name + "_C"]
        tau = 1.0 / (d.rate * d.time_constants[axis])
        assert math.isclose(C @ P @ C, d.sigma[axis] ** 2, rel_tol=1e-12)
        for k in (1, 5, 40):
            got = C @ np.linalg.matrix_power(phi, k) @ P @ C / d.sigma[axis] ** 2
            assert math.isclose(got, _dryden_rho(k, tau, axis), rel_tol=1e-9, abs_tol=1e-12)
        Lq = m[name + "_Lq"]
        assert np.allclose(phi @ P @ phi.T + Lq @ Lq.T, P, rtol=1e-12, atol=1e-14)


def test_one_seed_one_table_and_seeds_differ():
    d = CASES[0]
    a = d.table(turbulence_rng(3), 60.0)
    assert_array_equal(a, d.table(turbulence_rng(3), 60.0))
    assert not np.array_equal(a, d.table(turbulence_rng(4), 60.0))
    # prefix-consistent: a longer flight's table starts with the shorter one's
    assert_array_equal(d.table(turbulence_rng(3), 120.0)[: a.shape[0]], a)
    # its own stream: not the sensor noise's default_rng(seed)
    assert not np.array_equal(np.random.default_rng(3).standard_normal(5),
                              turbulence_rng(3).standard_normal(5))
    # heading rotates u into the world: the vertical is unchanged, the horizontal norm too
    b = Dryden(d.w20, d.altitude, d.airspeed, heading=1.1).table(turbulence_rng(3), 60.0)
    assert_array_equal(b[:, 2], a[:, 2])
    assert np.allclose(np.hypot(b[:, 0], b[:, 1]), np.hypot(a[:, 0], a[:, 1]), rtol=1e-12)


def test_table_interpolation_and_hold():
    pp = QuadrotorPlant("pelican").params()
    table = np.array([[1.0, 2.0, 3.0], [3.0, 6.0, -1.0], [5.0, 0.0, 0.0]])
    q = append_turbulence(pp, table, rate=4.0, t0=10.0)
    assert q.shape == (pp.shape[0] + 9,) and q[L.QP_TURB_START] == pp.shape[0]
    assert_array_equal(q[: L.QP_TURB_START], pp[: L.QP_TURB_START])
    assert turbulence_at(9.0, q) == (1.0, 2.0, 3.0)  # before the first row: the first row
    assert turbulence_at(10.25, q) == (3.0, 6.0, -1.0)
    assert np.allclose(turbulence_at(10.125, q), (2.0, 4.0, 1.0), rtol=0, atol=1e-15)
    assert turbulence_at(10.5, q) == (5.0, 0.0, 0.0) == turbulence_at(99.0, q)  # held
    with pytest.raises(ValueError, match="already"):
        append_turbulence(q, table, 4.0, 0.0)
    with pytest.raises(ValueError, match="shape"):
        append_turbulence(pp, table[:, :2], 4.0, 0.0)
    with pytest.raises(ValueError, match="rate"):
        append_turbulence(pp, table, 0.0, 0.0)
    rows = carry_turbulence(np.tile(pp, (2, 1)), q)
    assert rows.shape == (2, pp.shape[0])
    assert_array_equal(rows[:, L.QP_TURB_START], q[L.QP_TURB_START])


def test_turbulence_acts_exactly_as_the_same_mean_wind():
    """At any time, the derivative with the turbulence table equals the derivative with the
    mean wind set to the mean plus the table's value then (rotor drag, rolling moment and the
    body drag all see it through the airspeed)."""
    plant = QuadrotorPlant("pelican")
    pp = plant.pack(plant.config.with_wind((1.5, -0.5, 0.2)))
    pp[L.QP_LINEAR_DRAG] = (0.1, 0.2, 0.3)  # the body drag sees the airspeed too
    d = CASES[0]
    q = append_turbulence(pp, d.table(turbulence_rng(5), 20.0), d.rate, 0.0)
    rng = np.random.default_rng(0)
    x = plant.hover_state((0, 0, 1), yaw=0.3)
    x[L.QX_VEL] = (2.0, 1.0, -0.5)
    x[L.QX_OMEGA] = (0.3, -0.2, 0.1)
    x[L.QX_QUAT] = np.array([0.98, 0.1, -0.1, 0.12]) / np.linalg.norm([0.98, 0.1, -0.1, 0.12])
    w = x[L.QX_ROTOR] * 1.05
    for t in rng.uniform(0.0, 20.0, 25):
        got, want = np.empty(L.QX_N), np.empty(L.QX_N)
        quadrotor_deriv(t, x, w, q, got)
        gust = turbulence_at(t, q)
        mean = pp.copy()
        mean[L.QP_WIND] = pp[L.QP_WIND] + np.array(gust)
        quadrotor_deriv(t, x, w, mean, want)
        assert_array_equal(got, want)
        assert not np.array_equal(got[L.QX_VEL], _still(plant, pp, t, x, w))


def _still(plant, pp, t, x, w):
    out = np.empty(L.QX_N)
    quadrotor_deriv(t, x, w, pp, out)
    return out[L.QX_VEL]


# --- in flight ----------------------------------------------------------------------------------
def _hover_flight(turbulence, events=(), seed=1, duration=3.0):
    from blfquad.controllers.open_loop import ConstantWrench
    from blfquad.references.quadrotor import HoverReference
    from blfquad.sim.simulate import simulate

    plant = QuadrotorPlant(QuadrotorPlant("pelican").config.with_wind((1.0, 0.5, 0.0)),
                           turbulence=turbulence)
    hover = ConstantWrench([plant.config.total_mass() * plant.config.gravity, 0, 0, 0])
    x0 = plant.hover_state((0.0, 0.0, 2.0))
    return simulate(plant, hover, HoverReference((0.0, 0.0, 2.0)), x0, duration, seed=seed,
                    events=events, record_rate="full")


def test_turbulence_moves_the_vehicle_and_events_keep_it():
    from blfquad.sim.simulate import Event

    d = Dryden.of_intensity("light", altitude=2.0, airspeed=2.0)
    calm, gusty = _hover_flight(None), _hover_flight(d)
    assert calm.outcome.ok and gusty.outcome.ok
    assert not np.array_equal(calm.x, gusty.x)
    # same seed: the same flight; another seed: another one
    assert_array_equal(gusty.x, _hover_flight(d).x)
    assert not np.array_equal(gusty.x, _hover_flight(d, seed=2).x)
    # an event that changes nothing keeps the table (events replace the fixed part only); an
    # event dropping the turbulence would change the flight after it
    same = Event(1.3, lambda c: c, "nothing", kind="custom")
    assert_array_equal(gusty.x, _hover_flight(d, events=[same]).x)
    # zero intensity: the flight without turbulence, bit for bit
    assert_array_equal(calm.x, _hover_flight(Dryden(0.0, 2.0, 2.0)).x)


def test_prepared_run_carries_the_table_past_events_and_keeps_the_sensor_noise():
    from blfquad.sim.simulate import RunSpec, prepare
    from blfquad.studies import flight_kwargs, load_mission
    from blfquad.studies.controllers import build_controller

    over = {"duration": 30.0, "sensor": {"std_position": 0.01}}
    calm = load_mission("pipe", over)
    gusty = load_mission("pipe", over | {"wind": {"kind": "dryden", "intensity": "moderate"}})
    runs = []
    for m in (calm, gusty):
        ctrl = build_controller(m, "rsb")
        runs.append(prepare(RunSpec(**flight_kwargs(m, ctrl))))
    a, b = runs
    assert a.plant.params.shape == (L.QP_N,) and a.plant.params[L.QP_TURB_START] == 0
    d = gusty.turbulence
    n = d.rows(30.0)
    assert b.plant.params.shape == (L.QP_N + 3 * n,) and b.plant.params[L.QP_TURB_RATE] == d.rate
    assert b.plant.event_params.shape == (len(gusty.events), L.QP_N)
    assert np.all(b.plant.event_params[:, L.QP_TURB_START] == L.QP_N)
    assert_array_equal(b.sensor.noise, a.sensor.noise)  # its own stream: the noise is untouched
    # the mission's defaults: its mean height and the mean wind plus its mean ground speed
    assert math.isclose(d.w20, INTENSITIES["moderate"])
    assert d.airspeed > math.hypot(1.4142, 1.4142) and math.isclose(d.heading, math.pi / 4,
                                                                     rel_tol=1e-4)


def test_mission_wind_table_errors_name_the_field():
    from blfquad.config import ConfigError
    from blfquad.studies import load_mission

    for wind, match in (({"intensity": "light"}, "kind"), ({"kind": "dryden"}, "one of"),
                        ({"kind": "dryden", "w20": 1.0, "intensity": "light"}, "one of"),
                        ({"kind": "dryden", "intensity": "strong"}, "intensity"),
                        ({"kind": "dryden", "w20": 1.0, "altitude": 500.0}, "altitude")):
        with pytest.raises(ConfigError, match=match):
            load_mission("pipe", {"wind": wind})
    zero = load_mission("pipe", {"wind": {"kind": "dryden", "w20": 0.0}})
    assert zero.turbulence is None and zero.plant.turbulence is None


CAMPAIGN = """
name = "turbulence"
scenario = "hover_drop.toml"
runs = 8
seed = 20261224
controllers = ["geometric"]
chunk_size = 4
reading = "thesis"              # the printed gains: no design step (fast)
record_rate = 10
[vary]
turbulence.intensity = { dist = "choice", values = [0, 1, 2, 3] }
"""


def test_a_campaign_varies_the_turbulence_level(tmp_path):
    from test_campaigns import write_campaign

    from blfquad.campaigns.flight import Flyer
    from blfquad.campaigns.parameters import TURBULENCE_LEVELS
    from blfquad.campaigns.spec import load_campaign, run_seed
    from blfquad.config import merge
    from blfquad.studies import fly_mission, load_mission

    c = load_campaign(write_campaign(tmp_path, CAMPAIGN))
    f = Flyer(c)
    table = f.fly_chunk("geometric", list(range(8)))
    levels = table.column("input.turbulence.intensity").to_pylist()
    assert set(levels) >= {0.0, 3.0}
    for i, level in enumerate(levels):
        plant = f.setup(run_seed(c.spec.seed, i)).kwargs["plant"]
        label = TURBULENCE_LEVELS[int(level)]
        if label == "none":
            assert plant.turbulence is None
        else:
            assert plant.turbulence.w20 == INTENSITIES[label]
    # a turbulent run is `blfquad run` of the mission with the run's values, bit for bit
    i = next(i for i, v in enumerate(levels) if v > 0)
    seed = run_seed(c.spec.seed, i)
    over = merge(c.spec.overrides, f.overrides(seed, c.sample(seed)))
    assert over["wind"]["kind"] == "dryden"
    (flight,) = fly_mission(load_mission(c.scenario_path, over), ["geometric"]).flights
    row, res = f.fly(i, seed, "geometric")
    assert np.array_equal(res.x, flight.result.x)
    assert row["outcome"] == flight.result.outcome.kind.value


def test_the_terminal_says_the_wind_was_turbulent():
    from types import SimpleNamespace

    from blfquad.studies import load_mission, mission_text

    light = load_mission("pipe", {"wind": {"kind": "dryden", "intensity": "light"}})
    text = mission_text(SimpleNamespace(mission=light, flights=[]), [], width=100)
    assert "Dryden turbulence, W20 7.72 m/s" in text and "docs/world.md" in text
    calm = load_mission("pipe")
    assert "Dryden" not in mission_text(SimpleNamespace(mission=calm, flights=[]), [], width=100)
