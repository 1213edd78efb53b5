"""The inner loop's two inconsistencies (issue #23 B) and ``RobustGains.inner_loop``.

The proof's first step is ``V̇_1 = Σ D_i z_i ż_i = Σ D_i z_i (z_2,i − Λ1 z_i)`` with
``V_1 = ½ Σ log(k_i²/(k_i² − z_i²))`` and ``D_i = 1/(k_i² − z_i²)``: it needs
``ż_q = z_2q − Λ1q z_q`` exactly.  The printed law builds ``z_2q`` from Euler rates and the
unfiltered ``R_d``, so the identity fails; ``inner_loop = "consistent"`` builds it from the
analytic rate of the ``z_q`` it flies, so it holds (``docs/robust_law.md``).
"""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from blfquad import layout as L
from blfquad.controllers.robust import (
    FULL_STATE_ERROR_NAMES,
    RobustGains,
    RSBController,
    SMCController,
)
from blfquad.references.quadrotor import CircleReference
from blfquad.rotations import euler_to_quat_np
from blfquad.sim.simulate import simulate

RATE = 500  # Hz, control and recording: one recorded row per law call


class _RSBWithZ2(RSBController):
    """The RSB law reporting its ``z_2p, z_2q`` too (``robust_step`` writes them into the last six
    error slots when it is given twelve), with bounds on them too wide to matter."""

    n_error = 12
    error_names = FULL_STATE_ERROR_NAMES

    def error_bounds(self):
        lo, hi = super().error_bounds()
        wide = np.full(6, 1e9)
        return np.r_[lo, -wide], np.r_[hi, wide]


def _flight(pelican, **gains):
    """2 s on a circle from a tilted start, nominal model = the plant's, no disturbance."""
    cfg = pelican.config
    ctrl = _RSBWithZ2(mass=cfg.total_mass(), inertia=cfg.inertia, E_p=0.0, E_q=0.0,
                      disturbance_p=0.0, disturbance_q=0.0, **gains)
    ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.8)
    r0 = ref.evaluate(0.0)
    x0 = pelican.hover_state(r0[:3] + (0.02, -0.02, 0.01))
    x0[L.QX_VEL] = r0[3:6]
    x0[L.QX_QUAT] = euler_to_quat_np(0.06, -0.05, 0.04)
    res = simulate(pelican, ctrl, ref, x0, 2.0, physics_rate=1000, control_rate=RATE,
                   record_rate=RATE, seed=0)
    assert res.outcome.ok, res.outcome
    return ctrl.gains, res


def lyapunov_identity_residual(gains, t, e):
    """``‖dV_1/dt − Σ D z (z_2 − Λ1 z)‖ / ‖Σ D z (z_2 − Λ1 z)‖`` over a flight's attitude errors
    ``z = e[:, 3:6]``, ``z_2 = e[:, 9:12]``; ``dV_1/dt`` by central differences of the recorded
    ``V_1`` (samples ``t``, s)."""
    k, lam = np.asarray(gains.attitude_bound), np.asarray(gains.lambda1_q)
    z, z2 = e[:, 3:6], e[:, 9:12]
    V = 0.5 * np.sum(np.log(k ** 2 / (k ** 2 - z ** 2)), axis=1)
    D = 1.0 / (k ** 2 - z ** 2)
    formula = np.sum(D * z * (z2 - lam * z), axis=1)[1:-1]
    numeric = (V[2:] - V[:-2]) / (t[2:] - t[:-2])
    return float(np.linalg.norm(numeric - formula) / np.linalg.norm(formula))


@pytest.mark.parametrize("half", [True, False])
def test_consistent_inner_loop_obeys_the_proofs_first_lyapunov_step(pelican, half):
    gains, res = _flight(pelican, inner_loop="consistent", attitude_error_half=half)
    assert np.allclose(np.diff(res.t), 1.0 / RATE)
    # a flight with attitude errors worth checking: V_1 moves
    assert np.max(np.abs(res.e[:, 3:5])) > 0.01
    # O(h²) of the central difference only (h = 2 ms)
    assert lyapunov_identity_residual(gains, res.t, res.e) < 1e-2


def test_printed_inner_loop_breaks_the_identity_without_the_half(pelican):
    """The finding: with the printed z_2q = q̇ − α_q and c = 1, ż_q ≈ 2(ω − ω_d) while the law
    takes it as q̇ − q̇_d, so dV_1/dt ≈ 2 × the formula: a residual of the order of 1 (1.05
    measured; 0.29 with the ½, the filtered-vs-unfiltered and Euler-vs-body-rate parts)."""
    gains, res = _flight(pelican, inner_loop="printed", attitude_error_half=False)
    assert lyapunov_identity_residual(gains, res.t, res.e) > 0.5


def test_inner_loop_option_is_validated_and_packed():
    with pytest.raises(ValueError, match="inner_loop.*'exact'"):
        RobustGains(inner_loop="exact")
    assert RobustGains().inner_loop == "printed"
    a = RSBController().params()
    b = RSBController(inner_loop="consistent").params()
    assert a.shape == b.shape
    changed = np.flatnonzero(a != b)
    assert changed.size == 1  # one slot, and nothing else of the layout moves


def test_consistent_error_is_taken_against_the_filtered_attitude(pelican, rng):
    """At the first call the filter starts on (φ_d, θ_d), so both forms agree in z_q; a step in
    the commanded tilt then moves the printed z_q at once and the consistent one only as the
    filter follows."""
    y = pelican.hover_state((0.0, 0.0, 1.0))[:13]
    y[L.QX_QUAT] = euler_to_quat_np(0.03, -0.02, 0.01)
    r = np.zeros(L.QR_N)
    r[2] = 1.0
    printed, consistent = SMCController(), SMCController(inner_loop="consistent")
    a0, b0 = printed.update(0.0, y, r), consistent.update(0.0, y, r)
    assert_allclose(a0.error[3:6], b0.error[3:6], atol=1e-12)
    r[6] = 2.0  # a step in the desired x acceleration tilts R_d
    a1, b1 = printed.update(0.002, y, r), consistent.update(0.002, y, r)
    assert_allclose(a1.error[:3], b1.error[:3])  # the same outer loop
    dp = abs(a1.error[4] - a0.error[4])
    dc = abs(b1.error[4] - b0.error[4])
    assert dp > 0.05 and dc < 0.2 * dp
