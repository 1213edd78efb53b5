"""The controller interface shared by every controller in blfquad.

A controller is one compiled step function with the engine's signature::

    step(t, y, r, cp, mem, u, e)

reading time ``t`` (s), measurement ``y``, reference ``r`` and its parameter vector ``cp``,
updating its memory ``mem`` in place and writing the command ``u`` and the tracking error ``e``
that its bounds refer to.  The same function flies inside the compiled engine and behind
:meth:`Controller.update`, the Python door for onboard loops and adapters: one implementation of
each control law, two doors into it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Command:
    """A controller's output at one instant.

    Attributes
    ----------
    level : str
        ``"wrench"`` (collective thrust N, body moments N·m) or ``"joint_torque"`` (N·m).
    values : ndarray
        The command in that level's layout (see :mod:`blfquad.layout`).
    error : ndarray
        The tracking error the controller computed (its bounds refer to this).
    """

    level: str
    values: np.ndarray
    error: np.ndarray


class Controller(ABC):
    """Base class of all controllers.

    Subclasses set the class attributes and implement :meth:`params` and, if they keep state,
    :meth:`initial_memory`.

    Attributes
    ----------
    name : str
        Short name for tables and figures (e.g. ``"rsb"``).
    plant_kind : str
        ``"quadrotor"`` or ``"euler_lagrange"``: which measurement/reference layouts it reads.
    command_level : str
        Level of the command it writes (see :class:`Command`).
    n_command, n_error : int
        Lengths of ``u`` and ``e``.
    error_names : tuple of str
        Names of the ``n_error`` error components, for tables and messages.
    stop_on_violation : bool
        True for laws that are undefined outside their bounds (BLFs): the engine ends such a run
        at the first violation instead of flying on with a meaningless command.
    """

    name: str = "controller"
    plant_kind: str
    command_level: str
    n_command: int
    n_error: int
    error_names: tuple[str, ...]
    stop_on_violation: bool = False

    def __init__(self):
        self._mem = None

    @property
    @abstractmethod
    def step_fn(self):
        """The compiled step function."""

    @abstractmethod
    def params(self) -> np.ndarray:
        """Parameter vector ``cp``, shape (P,), read by the step function."""

    def initial_memory(self) -> np.ndarray:
        """Fresh memory vector for one run (default: one slot, unused)."""
        return np.zeros(1)

    def error_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds ``(lo, hi)`` of the tracking error, each shape (n_error,).

        A run violates them when ``e <= lo`` or ``e >= hi``; controllers without bounds return
        infinities (the default), and analysis may impose the study's bounds instead.
        """
        return np.full(self.n_error, -np.inf), np.full(self.n_error, np.inf)

    # --- the Python door --------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the memory of previous :meth:`update` calls."""
        self._mem = None

    def update(self, t: float, measurement, reference) -> Command:
        """Compute one command outside the engine (same compiled law as in simulation).

        Parameters
        ----------
        t : float
            Time, s.  Controllers with memory (integrators, filters) use successive ``t``.
        measurement : array_like
            Measurement in the plant kind's layout (e.g. quadrotor ``y``, 13 entries).
        reference : array_like
            Reference in the plant kind's layout.
        """
        if self._mem is None:
            self._mem = self.initial_memory()
            self._cp = self.params()
        u = np.empty(self.n_command)
        e = np.empty(self.n_error)
        self.step_fn(
            float(t), np.ascontiguousarray(measurement, float),
            np.ascontiguousarray(reference, float), self._cp, self._mem, u, e,
        )
        return Command(self.command_level, u, e)
