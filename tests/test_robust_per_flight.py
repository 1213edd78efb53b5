"""What the robust step computes once per flight instead of at every call (issue #29): the
command filter's transition kept in the memory, the ΔC weights derived into ``cp``, and the
borrowed arrays its body runs on.  Each must change no number of the law."""

import numpy as np
import pytest
from numba import njit

from blfquad import layout as L
from blfquad.controllers import robust as R
from blfquad.controllers.attitude import attitude_el_model
from blfquad.controllers.robust import (
    ROBUST_MEMORY,
    ROBUST_PARAMS,
    RobustGains,
    RSBController,
    command_filter_transition,
    rho_q_factors_sc,
    rho_q_factors_weighted,
    robust_body,
    robust_step,
    static_robust_body,
    static_robust_step,
)
from blfquad.sim.scratch import borrowed


def _inputs(rng, n):
    """``n`` measurements near hover with a few degrees of tilt, and references."""
    Y = np.zeros((n, L.QX_N))
    Y[:, 2] = 1.0
    Y[:, :3] += rng.normal(0.0, 0.05, (n, 3))
    Y[:, 3:6] = rng.normal(0.0, 0.2, (n, 3))
    q = np.c_[np.ones(n), rng.normal(0.0, 0.1, (n, 3))]
    Y[:, L.QX_Q0:L.QX_Q0 + 4] = q / np.linalg.norm(q, axis=1, keepdims=True)
    Y[:, L.QX_W0:L.QX_W0 + 3] = rng.normal(0.0, 0.5, (n, 3))
    Rf = np.zeros((n, L.QR_N))
    Rf[:, 2] = 1.0
    Rf[:, L.QR_A0:L.QR_A0 + 3] = rng.normal(0.0, 0.3, (n, 3))
    Rf[:, L.QR_YAW] = rng.uniform(-1.0, 1.0, n)
    return Y, Rf


def _fly(cp, t, Y, Rf, forget_phi):
    """Commands and memories of ``robust_step`` over the inputs; ``forget_phi``: clear the
    kept transition before every step, so that each step computes it afresh."""
    mem = np.zeros(ROBUST_MEMORY.n)
    u, e = np.zeros(L.QU_N), np.zeros(L.QE_N)
    out = []
    for k in range(len(t)):
        if forget_phi:
            mem[R._M_FDT] = 0.0
        robust_step(t[k], Y[k], Rf[k], cp, mem, u, e)
        out.append(np.r_[u, e, mem[:R._M_FDT]])
    return np.array(out)


@pytest.mark.parametrize("zeta", [0.7, 1.0, 1.5])
def test_the_kept_filter_transition_changes_no_number(rng, zeta):
    """At a fixed rate and at intervals that change (a 2 ms gap now and then), the step with
    the transition kept gives the step that computes it every time, bit for bit."""
    cp = RSBController(E_p=0.1, E_q=0.1, filter_damping=zeta).params()
    n = 300
    Y, Rf = _inputs(rng, n)
    for t in (np.arange(n) * 1e-3, np.cumsum(np.where(rng.random(n) < 0.1, 2e-3, 1e-3))):
        kept, fresh = _fly(cp, t, Y, Rf, False), _fly(cp, t, Y, Rf, True)
        assert np.array_equal(kept, fresh)


def test_the_kept_transition_is_the_one_of_the_last_interval():
    cp = RSBController().params()
    mem = np.zeros(ROBUST_MEMORY.n)
    y = np.zeros(L.QX_N)
    y[L.QX_Q0] = 1.0
    r, u, e = np.zeros(L.QR_N), np.zeros(L.QU_N), np.zeros(L.QE_N)
    for t in (0.0, 0.004, 0.008, 0.010):
        robust_step(t, y, r, cp, mem, u, e)
    phi = np.empty((2, 2))
    command_filter_transition(cp[R._FW], cp[R._FZ], 0.010 - 0.008, phi)
    assert mem[R._M_FDT] == 0.010 - 0.008
    assert np.array_equal(mem[R._M_PHI:R._M_PHI + 4], phi.ravel())


def test_the_derived_weights_are_the_ones_rho_q_factors_computes(rng):
    g = RobustGains(E_q=0.27, inertia=(0.011, 0.013, 0.021))
    cp = g.pack(R.MODE_RSB)
    inertia = np.asarray(g.inertia)
    assert np.array_equal(cp[R._DI:R._DI + 3], g.E_q * inertia / (1.0 - g.E_q))
    for _ in range(20):
        phi, theta = rng.uniform(-0.8, 0.8, 2)
        qd = rng.normal(0.0, 1.0, 3)
        J, C = np.empty((3, 3)), np.empty((3, 3))
        attitude_el_model(phi, theta, qd, inertia, J, C)
        sc = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
        a, b = np.zeros(2), np.zeros(2)
        rho_q_factors_sc(g.E_q, J, *sc, qd, inertia, a)
        rho_q_factors_weighted(g.E_q, cp[R._DI:R._DI + 3], J, *sc, qd, b)
        assert np.array_equal(a, b)


def test_a_short_memory_or_parameter_vector_is_refused():
    """Compiled code does not check its indices: a memory from before the records grew would
    be written past its end, so the step refuses it, and so do the bodies the laws fly."""
    cp = RSBController().params()
    y = np.zeros(L.QX_N)
    y[L.QX_Q0] = 1.0
    r, u, e = np.zeros(L.QR_N), np.zeros(L.QU_N), np.zeros(L.QE_N)
    for step in (robust_step, static_robust_step, robust_body, static_robust_body):
        with pytest.raises(ValueError, match="shorter"):
            step(0.0, y, r, cp, np.zeros(ROBUST_MEMORY.n - 5), u, e)
        with pytest.raises(ValueError, match="shorter"):
            step(0.0, y, r, cp[:ROBUST_PARAMS.n - 3], np.zeros(ROBUST_MEMORY.n), u, e)


@njit
def _through_borrowed(a, b):
    """Sum of ``a`` read through a borrowed view, and ``b`` doubled through one."""
    va, vb = borrowed(a), borrowed(b)
    s = 0.0
    for i in range(va.shape[0]):
        for j in range(va.shape[1]):
            s += va[i, j] * (i + 1) + j
    for i in range(vb.shape[0]):
        vb[i] *= 2.0
    return s, va.shape[0], va.shape[1], va.strides[0], va.strides[1]


def test_a_borrowed_view_is_the_same_array(rng):
    """Same data, shape and strides (a non-contiguous view too), writes reach the owner."""
    base = rng.normal(size=(6, 8))
    a = base[::2, 1::3]
    b = rng.normal(size=5)
    want_s = sum(a[i, j] * (i + 1) + j for i in range(a.shape[0]) for j in range(a.shape[1]))
    b0 = b.copy()
    s, n0, n1, s0, s1 = _through_borrowed(a, b)
    assert (n0, n1, s0, s1) == (*a.shape, *a.strides)
    assert s == pytest.approx(want_s, rel=1e-15)
    assert np.array_equal(b, 2.0 * b0)
