"""The plant interface: what the simulation engine needs from a model of a physical system."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numpy as np


class Plant(ABC):
    """A simulated physical system (never a controller's design model).

    A plant supplies two compiled functions with the engine's signatures
    (``deriv(t, x, u_in, pp, out)`` and ``post_step(x, pp)``) and packs its configuration into
    the flat float64 parameter vector those functions read.  The configuration object is
    immutable; events build modified copies of it (see :class:`blfquad.sim.simulate.Event`).

    Attributes
    ----------
    name : str
        Short name used in tables and file names.
    kind : str
        ``"quadrotor"`` or ``"euler_lagrange"``; controllers and references must match it.
    nx : int
        State length.
    n_input : int
        Length of the plant input (e.g. rotor-speed commands, joint torques).
    config : Any
        The immutable configuration the parameter vector is packed from.
    """

    name: str
    kind: str  # "quadrotor" or "euler_lagrange": the layouts it speaks
    nx: int
    n_input: int
    config: Any

    @property
    @abstractmethod
    def deriv(self):
        """Compiled state derivative ``deriv(t, x, u_in, pp, out)``."""

    @property
    @abstractmethod
    def post_step(self):
        """Compiled projection applied after each step, ``post_step(x, pp)``."""

    @property
    def block_deriv(self):
        """:attr:`deriv` over a structure-of-arrays block of ``layout.SOA_BLOCK`` vehicles, bit
        for bit (``deriv``'s signature on flat blocks: component ``i`` of vehicle ``b`` at
        ``i * SOA_BLOCK + b``); the batch kernel ``sim.engine.run_blocks`` integrates with it.
        None (the default): the plant's batches fly one vehicle at a time."""
        return None

    @property
    def block_post_step(self):
        """:attr:`post_step` over a block, as :attr:`block_deriv` (None when that is None)."""
        return None

    @abstractmethod
    def pack(self, config: Any) -> np.ndarray:
        """Parameter vector, shape (P,), of a configuration of this plant."""

    @abstractmethod
    def default_sensor(self):
        """The sensor used when a run names none (perfect, read at the control rate)."""

    @abstractmethod
    def default_actuator(self):
        """The actuator stage used when a run names none."""

    def params(self) -> np.ndarray:
        """Parameter vector of the plant's own configuration."""
        return self.pack(self.config)

    def derivative(self, t: float, x: np.ndarray, u_in: np.ndarray) -> np.ndarray:
        """State derivative at ``(t, x)`` under input ``u_in`` (Python door, for tests)."""
        out = np.empty(self.nx)
        self.deriv(float(t), np.asarray(x, float), np.asarray(u_in, float), self.params(), out)
        return out
