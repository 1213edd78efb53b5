"""The robust laws in C (``csrc/blf_law.c``) against the compiled Numba law they port.

The C law runs in float32 (as on the Crazyflie's FPU) and the Numba law in float64, so they
agree to float32 precision, not to the bit: each case's command difference is measured against
the command's own size, component group by group (thrust; moments), and the worst case over
10⁴ random gains, states, references and memories is held to a stated tolerance.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from blfquad import layout as L
from blfquad.controllers import c_law
from blfquad.controllers.robust import (
    MODE_FULL_STATE,
    ROBUST_MEMORY,
    ROBUST_PARAMS,
    FullStateBLFController,
    RobustGains,
    RSBController,
    robust_step,
)

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler on this machine: the C law is built here")

# The float32 tolerance of a command, relative to its size (see _relative).  float32 rounds
# each operation to 6e-8; the law's ~10³ operations, the barrier's 1/(k² − z²) at |z| ≤ 0.9 k
# and the cancellations of random aggressive gains amplify it.  Measured over these 10⁴ cases
# (seed below), moments, the worse group: median 1.4e-6, 99th percentile 9.0e-5, 99.9th
# 4.4e-4, worst 2.8e-3.  The same source in double equals the compiled law to the bit (below),
# so none of it is a porting error.  Held to: median 1e-5, 99 % 1e-3, worst 1e-2.
TOL_MEDIAN, TOL_99, TOL_WORST = 1e-5, 1e-3, 1e-2


def random_case(rng: np.random.Generator):
    """Random gains (every mode, form and option the C port covers), a measurement and
    reference with every barriered error inside 0.9 of its bound (the state drawn again until
    it is: the laws are undefined outside) and a thrust of at least 0.3 m̄g, and a memory
    (fresh, or a running filter)."""
    cp = _draw_gains(rng)
    hi = _bounds(cp)
    m_g = cp[ROBUST_PARAMS.offset("mass")] * cp[ROBUST_PARAMS.offset("gravity")]
    e, u = np.zeros(12), np.zeros(L.QU_N)
    while True:
        t, y, r = _draw_state(rng, cp)
        # the memory a flight would have: fresh, or the command filter run over a few steps of
        # these inputs before t (a filter state unrelated to the desired attitude would ask for
        # rates no flight sees, thousands of rad/s², where any float32 law cancels digits)
        mem = np.zeros(ROBUST_MEMORY.n)
        if rng.integers(2):
            dt = rng.uniform(1e-3, 0.02)
            for k in range(int(rng.integers(1, 20)), 0, -1):
                robust_step(t - k * dt, y, r, cp, mem, u, e)
        robust_step(t, y, r, cp, mem.copy(), u, e)
        # and a thrust of at least 0.3 m̄g: where the desired force points down or through zero
        # the desired attitude is not a continuous function of the state (a 1e-8 change of an
        # input flips it, in float64 as in float32), and no two implementations can agree there
        if np.all(np.abs(e[:len(hi)]) < 0.9 * hi) and u[0] > 0.3 * m_g:
            return t, y, r, cp, mem


def _gain(cp, name):
    return cp[ROBUST_PARAMS.slice(name)]


def _bounds(cp) -> np.ndarray:
    """The bounds of the errors the law in ``cp`` barriers: position and attitude, and for the
    full state ``k_2 = k̇ + Λ1 k`` of ``z_2p, z_2q``."""
    kp, kq = _gain(cp, "k_p"), _gain(cp, "k_q")
    if cp[ROBUST_PARAMS.offset("mode")] != MODE_FULL_STATE:
        return np.r_[kp, kq]
    return np.r_[kp, kq, _gain(cp, "k_pd") + _gain(cp, "lambda1_p") * kp,
                 _gain(cp, "k_qd") + _gain(cp, "lambda1_q") * kq]


def _draw_gains(rng: np.random.Generator) -> np.ndarray:
    def three(lo, hi):
        return tuple(rng.uniform(lo, hi, 3))

    g = RobustGains(
        position_bound=three(0.1, 1.0), attitude_bound=three(0.15, 0.6),
        velocity_bound=three(0.3, 2.0), attitude_rate_bound=three(0.3, 3.0),
        lambda1_p=three(0.1, 5.0), lambda2_p=three(1.0, 10.0),
        lambda1_q=three(2.0, 30.0), lambda2_q=three(2.0, 20.0),
        # inertia over mass from the Crazyflie's 5e-4 m² to the Pelican's 0.013 and beyond
        mass=(m := rng.uniform(0.02, 2.0)), inertia=tuple(m * rng.uniform(4e-4, 0.02, 3)),
        E_p=rng.uniform(0.0, 0.5), E_q=rng.uniform(0.0, 0.5),
        eps_p=rng.uniform(0.05, 1.0), eps_q=rng.uniform(0.05, 1.0),
        disturbance_p=rng.uniform(0.0, 1.0), disturbance_q=rng.uniform(0.0, 0.05),
        filter_frequency=rng.uniform(10.0, 80.0), filter_damping=rng.uniform(0.5, 1.5),
        rho_form=str(rng.choice(["thesis", "lumped"])),
        attitude_error_half=bool(rng.integers(2)),
        saturation=str(rng.choice(["vector", "axis"])),
        inner_loop=str(rng.choice(["printed", "consistent"])))
    return g.pack(int(rng.integers(3)), robust=bool(rng.integers(2)))


def _draw_state(rng: np.random.Generator, cp: np.ndarray):
    r = np.zeros(L.QR_N)
    r[L.QR_POS] = rng.uniform(-2, 2, 3)
    r[L.QR_VEL] = rng.uniform(-1, 1, 3)
    r[L.QR_ACC] = rng.uniform(-2, 2, 3)
    r[L.QR_YAW] = rng.uniform(-np.pi, np.pi)
    r[L.QR_YAW_RATE], r[L.QR_YAW_ACC] = rng.uniform(-0.5, 0.5, 2)
    y = np.zeros(L.QY_N)
    kp, lam = _gain(cp, "k_p"), _gain(cp, "lambda1_p")
    y[L.QX_POS] = r[L.QR_POS] + rng.uniform(-0.9, 0.9, 3) * kp
    # velocity errors that keep z_2p = ż + Λ1 z inside k_2 = k̇ + Λ1 k (full state)
    zd = rng.uniform(-0.9, 0.9, 3) * (_gain(cp, "k_pd") + lam * kp) - lam * (y[L.QX_POS]
                                                                            - r[L.QR_POS])
    y[L.QX_VEL] = r[L.QR_VEL] + zd
    # the attitude: the law's desired one (read back from its error at R = I, where
    # z_q = −2c sin(δ) n for R_d = exp(δ [n]×)), turned by δ_i ≈ ±0.8 k_q,i / 2c about the body
    # axes so that |z_q,i| ≲ 0.8 k_q,i
    t = rng.uniform(0.0, 30.0)
    y[L.QX_QUAT] = (1.0, 0.0, 0.0, 0.0)
    e, u = np.zeros(12), np.zeros(L.QU_N)
    robust_step(t, y, r, cp, np.zeros(ROBUST_MEMORY.n), u, e)
    c = cp[ROBUST_PARAMS.offset("half")]
    s = -e[L.QE_ATT] / (2 * c)
    n = np.linalg.norm(s)
    Rd = Rotation.from_rotvec(s / n * np.arcsin(min(n, 1.0)) if n > 0 else s)
    turn = Rotation.from_rotvec(rng.uniform(-0.8, 0.8, 3) * _gain(cp, "k_q") / (2 * c))
    qx, qy, qz, qw = (Rd * turn).as_quat()
    y[L.QX_QUAT] = (qw, qx, qy, qz)
    y[L.QX_OMEGA] = rng.uniform(-0.3, 0.3, 3)
    return t, y, r


def _relative(a, b, cp):
    """|a − b| per group (thrust, moments) over the group's size in ``b``, or over its hover
    scale where that is larger (a thrust near zero, the force nearly across the body's z axis,
    or moments near zero have no relative precision): ``m̄ g`` N and ``max J̄ · 1 rad/s²``."""
    m, inertia = cp[ROBUST_PARAMS.offset("mass")], cp[ROBUST_PARAMS.slice("inertia")]
    th = abs(a[0] - b[0]) / max(abs(b[0]), m * 9.81)
    mo = np.linalg.norm(a[1:] - b[1:]) / max(np.linalg.norm(b[1:]), inertia.max())
    return th, mo


def test_header_is_generated_from_the_declarations():
    """``csrc/blf_records.h`` is :func:`c_law.records_header` (regenerate it with that)."""
    assert (c_law.source_dir() / "blf_records.h").read_text(encoding="utf-8") \
        == c_law.records_header()


@pytest.fixture(scope="module")
def cases():
    """10⁴ random cases (seeded), with the compiled law's outputs for each."""
    rng = np.random.default_rng(20261224)
    out = []
    for _ in range(10_000):
        t, y, r, cp, mem = random_case(rng)
        m, u, e = mem.copy(), np.zeros(L.QU_N), np.zeros(12)
        robust_step(t, y, r, cp, m, u, e)
        out.append(((t, y, r, cp, mem), (u, e, m)))
    return out


def _run_c(lib, t, y, r, cp, mem):
    m, u, e = mem.copy(), np.zeros(L.QU_N), np.zeros(12)
    lib.blf_host_step(t, y.ctypes.data, r.ctypes.data, cp.ctypes.data, m.ctypes.data,
                      u.ctypes.data, e.ctypes.data, 12)
    return u, e, m


def test_c_source_in_double_equals_numba_law_bit_for_bit(cases):
    """The C source built in double precision (``-DBLF_DOUBLE``) gives the compiled law's
    command, error and memory to the bit on every case: the port is the law, operation for
    operation, and what the float32 build differs by is float32's rounding alone."""
    lib = c_law.host_library(double=True)
    for (t, y, r, cp, mem), (u_n, e_n, m_n) in cases:
        u, e, m = _run_c(lib, t, y, r, cp, mem)
        assert np.array_equal(u, u_n) and np.array_equal(e, e_n) and np.array_equal(m, m_n), \
            (t, u, u_n)


def test_c_law_equals_numba_law_to_float32_precision(cases):
    """10⁴ random cases: the float32 C law's command, error and memory agree with the float64
    compiled law to the tolerances above."""
    lib = c_law.host_library()
    rows = []  # thrust, moments, error, memory
    f = slice(ROBUST_MEMORY.offset("filter"), ROBUST_MEMORY.slice("filter_in").stop)
    for (t, y, r, cp, mem), (u_n, e_n, m_n) in cases:
        u_c, e_c, m_c = _run_c(lib, t, y, r, cp, mem)
        th, mo = _relative(u_c, u_n, cp)
        hi = _bounds(cp)  # the error's difference as a fraction of its bound: what keeping it sees
        err = np.max(np.abs(e_c - e_n)[:len(hi)] / hi)
        # memory: the filter and its held inputs (rad, rad/s), relative beyond 1
        mm = np.max(np.abs(m_c - m_n)[f] / np.maximum(np.abs(m_n[f]), 1.0))
        rows.append((th, mo, err, mm))
    a = np.array(rows)
    cmd = a[:, :3]
    assert np.all(np.median(cmd, axis=0) < TOL_MEDIAN), np.median(cmd, axis=0)
    assert np.all(np.percentile(cmd, 99, axis=0) < TOL_99), np.percentile(cmd, 99, axis=0)
    assert np.all(cmd.max(axis=0) < TOL_WORST), f"worst (thrust, moments, error) {cmd.max(0)}"
    assert a[:, 3].max() < 1e-4, f"worst memory difference {a[:, 3].max()}"


def test_c_law_refuses_what_it_does_not_port():
    """Funnel and adaptive parameters are refused with the reason, not flown differently."""
    cp = RobustGains().pack(1, adaptive=True)
    with pytest.raises(c_law.CLawError, match="adaptive"):
        c_law.check_params(cp)
    cp = RobustGains().pack(1)
    cp[c_law.ROBUST_PARAMS.offset("funnel")] = 1.0
    with pytest.raises(c_law.CLawError, match="funnel"):
        c_law.check_params(cp)
    with pytest.raises(c_law.CLawError, match="parameters"):
        c_law.check_params(np.zeros(5))


@pytest.mark.parametrize("law", [RSBController, FullStateBLFController])
def test_c_law_flies_like_the_numba_law(law):
    """A 10 s closed-loop flight of the chapter-3 pipe (rsb) and the tray (fsblf) mission, in the
    designed reading (which flies them inside their bounds), with the C law stepping agrees
    with the Numba-law flight: the same outcome over the whole flight, position within 10 µm
    (measured: 2.5e-8 m on the pipe, 1.4e-7 m on the tray)."""
    from blfquad.studies import fly_mission
    from blfquad.studies.readings import load_reading

    name = "pipe" if law is RSBController else "tray"
    ctrl = law.name + "-c"
    mission, _ = load_reading(name, "designed", {"duration": 10.0})
    a, b = (f.result for f in fly_mission(mission, [law.name, ctrl]).flights)
    assert a.outcome == b.outcome and not a.ended, (a.outcome, b.outcome)
    assert a.t[-1] == b.t[-1] >= 10.0 - 1e-9
    dp = np.max(np.abs(a.x[:, L.QX_POS] - b.x[:, L.QX_POS]))
    assert dp < 1e-5, f"{name}: C and Numba flights differ by {dp:.2e} m in position"


@pytest.mark.parametrize("name, reading, law", [("pipe", "designed", RSBController),
                                                 ("pipe", "thesis", RSBController),
                                                 ("tray", "designed", FullStateBLFController)])
def test_c_law_in_double_flies_the_numba_laws_flights_bit_for_bit(name, reading, law,
                                                                   monkeypatch):
    """Whole mission flights (the payload's pick-up and release included; the thesis reading
    leaves a bound at 0.072 s) stepping the double-precision build record every array equal to
    the compiled law's: what ``docs/compile_time.md`` (eighth part) uses to fly the RSB's first
    flight without the law's Numba compile and isolate that compile's share of it."""
    from blfquad.studies import fly_mission
    from blfquad.studies.readings import load_reading

    mission, _ = load_reading(name, reading, {})
    a = fly_mission(mission, [law.name]).flights[0].result
    monkeypatch.setattr(law, "step_fn", property(lambda self: c_law.c_step(double=True)))
    b = fly_mission(mission, [law.name]).flights[0].result
    assert a.outcome == b.outcome
    arrays = {k: v for k, v in vars(a).items() if isinstance(v, np.ndarray)}
    assert len(arrays) >= 8 and a.t[-1] > 0.05
    for k, v in arrays.items():
        assert np.array_equal(v, getattr(b, k), equal_nan=True), k
