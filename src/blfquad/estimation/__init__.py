"""Onboard estimators: attitude (Mahony complementary filter), position/velocity Kalman filter
with latency compensation, constant-acceleration target tracking, and the onboard stack that
flies them as a sensor (:class:`OnboardEstimator`)."""

from .attitude import MahonyFilter, mahony_update
from .kalman import PositionVelocityKF, ca_kalman_track, kf_step
from .onboard import OnboardEstimator

__all__ = ["MahonyFilter", "OnboardEstimator", "PositionVelocityKF", "ca_kalman_track",
           "kf_step", "mahony_update"]
