"""The reference interface: a compiled ``ref_fn(t, rp, r)`` and its parameter vector."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np


class Reference(ABC):
    """A desired trajectory with the derivatives controllers need.

    Attributes
    ----------
    plant_kind : str
        ``"quadrotor"`` (layout ``QR_*``) or ``"euler_lagrange"`` (``q_d, q̇_d, q̈_d``).
    size : int
        Length of the reference vector.
    """

    plant_kind: str
    size: int

    @property
    @abstractmethod
    def fn(self):
        """Compiled ``ref_fn(t, rp, r)``."""

    @abstractmethod
    def params(self) -> np.ndarray:
        """Parameter vector ``rp``."""

    def evaluate(self, t) -> np.ndarray:
        """Reference at time(s) ``t``: shape (size,) for a scalar, (N, size) for an array."""
        ts = np.atleast_1d(np.asarray(t, float))
        out = np.empty((ts.size, self.size))
        rp = self.params()
        for i, ti in enumerate(ts):
            self.fn(float(ti), rp, out[i])
        return out[0] if np.ndim(t) == 0 else out
