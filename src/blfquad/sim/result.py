"""Results of simulation runs: fixed shapes, an :class:`Outcome`, and the saturation record.

Every recorded signal also has a name and a unit (:meth:`SimResult.signal`,
:attr:`SimResult.names`, :attr:`SimResult.units`, see :func:`signal_layout`), and a run converts
to a pandas DataFrame (:meth:`SimResult.to_frame`) or a Parquet file (:meth:`SimResult.to_parquet`).
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import layout as L


class OutcomeKind(enum.Enum):
    """How a run ended, with what each kind means for the flight beside it.

    The one outcome rule of the project (studies, claims, baselines, envs and campaigns ask it):

    * :attr:`ends_flight` -- the engine always stops the run on this kind: ``diverged``,
      ``command not finite``, ``infeasible start``, ``crashed``.  ``bound violated`` and
      ``collided`` stop a run only when it asked (``stop_on_violation``, ``stop_on_collision``);
      :attr:`SimResult.ended` knows whether this run stopped.
    * :attr:`loses_vehicle` -- after this kind the vehicle is gone: ``crashed`` (ground, world
      box, beyond the physical limits), ``diverged`` (a non-finite state) and ``command not
      finite`` (the controller failed: a real vehicle's motors get no usable command).  A contact
      that ended the flight is lost too (:attr:`SimResult.lost`).
    * :attr:`fails_numerically` -- the closed loop itself failed (``diverged``, ``command not
      finite``): the campaigns' ``failed`` column.

    A campaign's rows hold the kinds as strings, and one more: ``"error"``
    (:data:`ERROR_OUTCOME`, a Python exception while setting up or flying the run; not an engine
    outcome).  :meth:`of` reads both: an error ends the flight (nothing was flown after it) and
    fails, but does not say the vehicle was lost (the harness failed, not the flight).
    """

    COMPLETED = "completed"
    BOUND_VIOLATED = "bound violated"
    DIVERGED = "diverged"
    INFEASIBLE_START = "infeasible start"
    COMMAND_NOT_FINITE = "command not finite"
    COLLIDED = "collided"
    CRASHED = "crashed"

    @property
    def ends_flight(self) -> bool:
        """The engine stops every run that ends with this kind (nothing is flown after it)."""
        return self in _ENDS_FLIGHT

    @property
    def loses_vehicle(self) -> bool:
        """The vehicle is gone after this kind (see the class docstring)."""
        return self in _LOSES_VEHICLE

    @property
    def fails_numerically(self) -> bool:
        """The closed loop failed: a non-finite state or command."""
        return self in (OutcomeKind.DIVERGED, OutcomeKind.COMMAND_NOT_FINITE)

    @classmethod
    def of(cls, value: str) -> OutcomeRow:
        """The rule for an outcome *string* of a campaign row (``OutcomeKind.value`` or
        :data:`ERROR_OUTCOME`).

        Examples
        --------
        >>> OutcomeKind.of("command not finite").loses_vehicle
        True
        >>> OutcomeKind.of("error").ends_flight, OutcomeKind.of("error").loses_vehicle
        (True, False)
        """
        if value == ERROR_OUTCOME:
            return OutcomeRow(value, ends_flight=True, loses_vehicle=False,
                              fails_numerically=True)
        kind = cls(value)
        return OutcomeRow(value, kind.ends_flight, kind.loses_vehicle, kind.fails_numerically)

    @classmethod
    def from_status(cls, status: int) -> OutcomeKind | None:
        """The kind of an engine status code (``info[INFO_STATUS]``); None for the engine's
        internal ``NOISE_EXHAUSTED`` (the run is flown again)."""
        return _status_kinds().get(int(status))


@functools.cache
def _status_kinds() -> dict[int, OutcomeKind]:
    """Engine status code -> kind, built once (the engine is imported on first use: reading
    results needs no compiler)."""
    from . import engine as E

    return {E.COMPLETED: OutcomeKind.COMPLETED, E.BOUND_VIOLATED: OutcomeKind.BOUND_VIOLATED,
            E.DIVERGED: OutcomeKind.DIVERGED, E.INFEASIBLE_START: OutcomeKind.INFEASIBLE_START,
            E.COMMAND_NOT_FINITE: OutcomeKind.COMMAND_NOT_FINITE,
            E.COLLIDED: OutcomeKind.COLLIDED, E.CRASHED: OutcomeKind.CRASHED}


_ENDS_FLIGHT = frozenset({OutcomeKind.DIVERGED, OutcomeKind.COMMAND_NOT_FINITE,
                          OutcomeKind.INFEASIBLE_START, OutcomeKind.CRASHED})
_LOSES_VEHICLE = frozenset({OutcomeKind.CRASHED, OutcomeKind.DIVERGED,
                            OutcomeKind.COMMAND_NOT_FINITE})

#: The outcome of a campaign run whose set-up or measurement raised a Python exception (a bug,
#: never a flight result; not an :class:`OutcomeKind`).
ERROR_OUTCOME = "error"


@dataclass(frozen=True)
class OutcomeRow:
    """The outcome rule for one outcome string of a campaign row (:meth:`OutcomeKind.of`)."""

    value: str
    ends_flight: bool
    loses_vehicle: bool
    fails_numerically: bool


@dataclass(frozen=True)
class Outcome:
    """The end of a run, with a readable message.

    Attributes
    ----------
    kind : OutcomeKind
        ``CRASHED``: the flight ended where it stopped being physical — inside an obstacle whose
        contact ends flights (the ground), outside the world's bounds, or beyond the speed or
        body-rate :class:`~blfquad.sim.simulate.Limits`; nothing is recorded after ``time``.
        ``COLLIDED``: an obstacle was touched and the flight went on (or stopped there when
        asked to).
    message : str
        One sentence a person can act on (which quantity, when, where, the numbers).
    time : float or None
        When it happened, s (None for a completed run).
    position : tuple of 3 float or None
        Where (world frame, m) the vehicle's body origin was at ``time``, for ``CRASHED`` and
        ``COLLIDED`` (first contact) outcomes of quadrotor runs; None otherwise.
    speed : float or None
        Its speed ``|v|`` then, m/s (same cases).
    cause : str or None
        What ended or marked the run: the obstacle's name, ``"bounds"`` (left the world's box),
        ``"speed"`` or ``"body rate"`` (a limit exceeded); None for other outcomes.
    """

    kind: OutcomeKind
    message: str
    time: float | None = None
    position: tuple[float, float, float] | None = None
    speed: float | None = None
    cause: str | None = None

    @property
    def ok(self) -> bool:
        """True for a run that flew to the end inside every monitored bound."""
        return self.kind is OutcomeKind.COMPLETED

    def __str__(self) -> str:
        return f"{self.kind.value}: {self.message}"


class EventRecord(tuple):
    """One scheduled event of a run: the pair ``(time, label)`` with its ``kind`` and ``payload``.

    It unpacks, indexes and compares as the 2-tuple ``(time, label)`` (so ``for t, label in
    res.events`` keeps working) and carries the event's kind and payload as attributes.

    Attributes
    ----------
    time : float
        s.
    label : str
    kind : str
        One of :data:`blfquad.sim.simulate.EVENT_KINDS`.
    payload : str or None
        Name of the payload a pick or drop concerns.

    Examples
    --------
    >>> ev = EventRecord(37.0, "drop box", "drop", "box")
    >>> t, label = ev
    >>> (t, label, ev.kind, ev.payload)
    (37.0, 'drop box', 'drop', 'box')
    >>> ev == (37.0, "drop box")
    True
    """

    kind: str
    payload: str | None

    def __new__(cls, time: float, label: str, kind: str = "custom", payload: str | None = None):
        self = super().__new__(cls, (float(time), label))
        self.kind = kind
        self.payload = payload
        return self

    @property
    def time(self) -> float:
        return self[0]

    @property
    def label(self) -> str:
        return self[1]

    def __getnewargs__(self):
        return (self[0], self[1], self.kind, self.payload)

    def __repr__(self) -> str:
        return (f"EventRecord(time={self[0]!r}, label={self[1]!r}, kind={self.kind!r}, "
                f"payload={self.payload!r})")


@dataclass(frozen=True)
class Saturation:
    """How often and how much the actuator stage clipped the controller's commands.

    Attributes
    ----------
    steps : int
        Control steps in which at least one command was clipped.
    fraction : float
        ``steps`` over all control steps.
    mean_excess : float
        Mean, over clipped steps, of the norm of (commanded - delivered) command.
    max_thrust_excess : float
        Largest thrust shortfall or excess in one step, N (0 for non-rotor actuators).
    """

    steps: int
    fraction: float
    mean_excess: float
    max_thrust_excess: float

    @classmethod
    def from_stats(cls, sat: np.ndarray) -> Saturation:
        calls = max(sat[L.SAT_CALLS], 1.0)
        steps = int(sat[L.SAT_STEPS])
        return cls(
            steps=steps,
            fraction=float(steps / calls),
            mean_excess=float(sat[L.SAT_SUM] / steps) if steps else 0.0,
            max_thrust_excess=float(sat[L.SAT_MAX]),
        )


def _quadrotor_layout(nx: int, nr: int, nu: int, ne: int) -> list[tuple[str, str, int, str]]:
    out = []
    names = (["x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "wx", "wy", "wz"]
             + [f"rotor{i + 1}" for i in range(4)])
    units = ["m"] * 3 + ["m/s"] * 3 + ["1"] * 4 + ["rad/s"] * 3 + ["rad/s"] * 4
    out += [(n, "x", i, u) for i, (n, u) in enumerate(zip(names, units)) if i < nx]
    ref = []
    for stem, unit in (("", "m"), ("v", "m/s"), ("a", "m/s^2"), ("j", "m/s^3"), ("s", "m/s^4")):
        ref += [(f"{stem}{ax}_d", unit) for ax in "xyz"]
    ref += [("yaw_d", "rad"), ("yaw_rate_d", "rad/s"), ("yaw_acc_d", "rad/s^2")]
    out += [(n, "r", i, u) for i, (n, u) in enumerate(ref) if i < nr]
    cmd = [("thrust", "N"), ("moment_x", "N m"), ("moment_y", "N m"), ("moment_z", "N m")]
    out += [(n, "u", i, u) for i, (n, u) in enumerate(cmd) if i < nu]
    err = [(f"e_{n}", u) for n, u in zip(L.QE_NAMES, ["m"] * 3 + ["rad"] * 3)]
    err += [(f"e_{n}", u) for n, u in zip(L.QE_RATE_NAMES, ["m/s"] * 3 + ["rad/s"] * 3)]
    for i in range(ne):
        name, unit = err[i] if i < len(err) else (f"e{i}", "")
        out.append((name, "e", i, unit))
    return out


#: the columns of the cable payload's state (layout.SLUNG_STATE after the quadrotor's)
_SLUNG_COLUMNS = [(name, "x", L.SLUNG_STATE.offset(field) + i, unit)
                  for field, names, unit in (("load_pos", ("load_x", "load_y", "load_z"), "m"),
                                             ("load_vel", ("load_vx", "load_vy", "load_vz"),
                                              "m/s"),
                                             ("cable_taut", ("cable_taut",), "flag"),
                                             ("load_grounded", ("load_grounded",), "flag"))
                  for i, name in enumerate(names)]


def _el_layout(nx: int, nr: int, nu: int, ne: int) -> list[tuple[str, str, int, str]]:
    n = nu
    out = [(f"q{i + 1}", "x", i, "rad") for i in range(n)]
    out += [(f"dq{i + 1}", "x", n + i, "rad/s") for i in range(n)]
    for k, (stem, unit) in enumerate((("q", "rad"), ("dq", "rad/s"), ("ddq", "rad/s^2"))):
        out += [(f"{stem}{i + 1}_d", "r", k * n + i, unit) for i in range(n) if k * n + i < nr]
    out += [(f"tau{i + 1}", "u", i, "N m") for i in range(n)]
    out += [(f"e_q{i + 1}", "e", i, "rad") for i in range(min(n, ne))]
    out += [(f"e{i}", "e", i, "") for i in range(n, ne)]
    return out


def signal_layout(nx: int, nr: int, nu: int, ne: int) -> list[tuple[str, str, int, str]]:
    """``(name, array, column, unit)`` of every recorded signal of a run with these widths.

    A quadrotor (``nx`` = 17, ``nr`` = 18): state ``x y z`` (m), ``vx vy vz`` (m/s),
    ``qw qx qy qz`` (attitude quaternion body -> world), ``wx wy wz`` (body rates, rad/s),
    ``rotor1..4`` (rad/s); reference ``x_d .. z_d``, ``vx_d ..``, ``ax_d ..``, ``jx_d ..``,
    ``sx_d ..``, ``yaw_d``, ``yaw_rate_d``, ``yaw_acc_d``; command ``thrust`` (N),
    ``moment_x/y/z`` (N m); error ``e_x e_y e_z`` (m), ``e_phi e_theta e_psi`` (rad) and, for
    controllers that report them, the rate errors ``e_vx ..`` (m/s), ``e_phi_rate ..`` (rad/s).
    A quadrotor with a cable payload (``nx`` = 25, ``models.slung``): the same, then
    ``load_x load_y load_z`` (m), ``load_vx ..`` (m/s), ``cable_taut``, ``load_grounded``.
    An n-DoF Euler–Lagrange system (revolute joints): ``q1..qn`` (rad), ``dq1..`` (rad/s),
    ``q1_d``, ``dq1_d``, ``ddq1_d``, ``tau1..`` (N m), ``e_q1..`` (rad).  Other widths get
    ``x0, x1, ...`` without units.

    Examples
    --------
    >>> [row for row in signal_layout(4, 6, 2, 2) if row[1] == "u"]
    [('tau1', 'u', 0, 'N m'), ('tau2', 'u', 1, 'N m')]
    """
    if nx == L.QX_N and nr == L.QR_N:
        return _quadrotor_layout(nx, nr, nu, ne)
    if nx == L.SX_N and nr == L.QR_N:  # a quadrotor carrying a cable payload (models.slung)
        rows = _quadrotor_layout(L.QX_N, nr, nu, ne)
        return rows[:L.QX_N] + _SLUNG_COLUMNS + rows[L.QX_N:]
    if nx == 2 * nu and nr == 3 * nu:
        return _el_layout(nx, nr, nu, ne)
    return [(f"{a}{i}", a, i, "") for a, n in (("x", nx), ("r", nr), ("u", nu), ("e", ne))
            for i in range(n)]


@dataclass(frozen=True)
class HeldReference:
    """The reference a run's controller held at each of its N recorded rows, evaluated on demand.

    A reference is a function of time (``ref_fn(t, rp, r)``), so a run keeps the function and
    its parameters rather than 18 floats per row (40 % of a quadrotor recording):
    :meth:`values` evaluates it at each row's last control step with the compiled function the
    flight used, which gives the flight's values bit for bit.

    Attributes
    ----------
    fn : numba dispatcher
        The compiled ``ref_fn``.
    params : ndarray, shape (P,)
        Its parameter vector ``rp``.
    t0, dt : float
        Start time and physics step, s.
    ctrl_every, rec_every : int
        Physics steps per control step and per recorded row.
    n, size : int
        Rows N and reference length nr.
    """

    fn: object
    params: np.ndarray
    t0: float
    dt: float
    ctrl_every: int
    rec_every: int
    n: int
    size: int

    def values(self) -> np.ndarray:
        """The held reference, shape (N, nr)."""
        from .engine import compiled_held_references

        out = np.zeros((self.n, self.size))
        if self.n:
            compiled_held_references()(self.fn, self.params, self.t0, self.dt,
                                       self.ctrl_every, self.rec_every, out)
        return out


@dataclass(frozen=True)
class SimResult:
    """One simulated run.

    The outcome rule of a run, with :class:`OutcomeKind`'s, is read from :attr:`ended`,
    :attr:`lost` and :meth:`flown_span`.

    Attributes
    ----------
    t : ndarray, shape (N,)
        Recording times, s.
    x : ndarray, shape (N, nx)
        Plant state (true, not measured).
    r : ndarray, shape (N, nr)
        Reference held by the controller at each recording time (evaluated from
        ``held_reference`` on first access, then kept).
    u : ndarray, shape (N, nu)
        Command held at each recording time (zero-order hold).
    e : ndarray, shape (N, ne)
        Tracking error reported by the controller.
    outcome : Outcome
    error_lower, error_upper : ndarray, shape (ne,)
        The bounds the run was monitored against (at its start, when they vary in time).
    time_outside : ndarray, shape (ne,)
        Time each error component spent outside its bounds, s (at control rate).
    peak_ratio : ndarray, shape (ne,)
        Largest ``|e| / bound`` on the side of the error's sign (``> 1``: left the bound).
    saturation : Saturation
    controller, plant : str
        Names.
    rates : dict
        ``physics``, ``control``, ``sensor``, ``record`` rates in Hz.
    seed : int or None
        Seed of the run's random generator (sensor noise), for replay.
    events : list of EventRecord
        Scheduled events in time order: each unpacks as ``(time s, label)`` and has ``.kind``
        and ``.payload`` (e.g. ``[e.time for e in res.events if e.kind == "drop"]``).
    event_states : ndarray, shape (E, nx)
        Plant state at each event's exact time (e.g. a payload's release state).
    clearance : dict
        Smallest clearance to each obstacle of the world, m (negative: penetrated).
    controller_memory : ndarray, shape (M,), or None
        The controller's memory when the run ended (its internal state: e.g. the adapted
        gains of ``rsb-adaptive``, read by ``controller.adaptation(memory)``).
    bounds_t : (lower, upper) of ndarray, shape (N, ne), or None
        Time-varying bounds (a funnel law's ``k(t)``) at the recording times; None when the
        bounds are static.  :meth:`bounds_at_records` reads both cases.
    held_reference : HeldReference
        What :attr:`r` is evaluated from.
    horizon : float or None
        The time the run was to fly to, s (start plus duration).
    stopped_at : float or None
        When the engine stopped the run before its last step, s (the engine's end step,
        ``info[INFO_STEP]``); None when it flew every step.  It decides :attr:`ended`.

    """

    t: np.ndarray
    x: np.ndarray
    held_reference: HeldReference
    u: np.ndarray
    e: np.ndarray
    outcome: Outcome
    error_lower: np.ndarray
    error_upper: np.ndarray
    time_outside: np.ndarray
    peak_ratio: np.ndarray
    saturation: Saturation
    controller: str
    plant: str
    rates: dict
    seed: int | None = None
    events: list = field(default_factory=list)
    event_states: np.ndarray | None = None
    clearance: dict = field(default_factory=dict)
    controller_memory: np.ndarray | None = None
    bounds_t: tuple | None = None
    horizon: float | None = None
    stopped_at: float | None = None

    @functools.cached_property
    def r(self) -> np.ndarray:
        """Reference held by the controller at each recording time, shape (N, nr)."""
        return self.held_reference.values()

    # --- the outcome rule --------------------------------------------------------------------
    @property
    def ended(self) -> bool:
        """The engine stopped the run before its horizon (nothing was flown after
        :attr:`stopped_at`): any :attr:`OutcomeKind.ends_flight` kind before the last step, or a
        bound violated / a contact when the run was asked to stop on it."""
        return run_ended(self)

    @property
    def lost(self) -> bool:
        """The vehicle was lost: :attr:`OutcomeKind.loses_vehicle`, or a contact that ended the
        flight."""
        return run_lost(self)

    def flown_span(self, horizon: float | None = None) -> float:
        """How long the flight lasted, s: :attr:`stopped_at` if it :attr:`ended`, else
        ``horizon`` (default the run's own :attr:`horizon`; a controller that is only monitored
        flies on after a violation)."""
        h = self.horizon if horizon is None else horizon
        if h is None:
            raise ValueError("this result does not record its horizon: pass flown_span(horizon)")
        return run_flown_span(self, h)

    def bounds_at_records(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` at each recording time, each shape (N, ne): :attr:`bounds_t`, or
        the static bounds repeated."""
        if self.bounds_t is not None:
            return self.bounds_t
        return (np.tile(self.error_lower, (self.n, 1)), np.tile(self.error_upper, (self.n, 1)))

    @property
    def n(self) -> int:
        """Number of recorded samples N."""
        return self.t.shape[0]

    # --- named signals -----------------------------------------------------------------------
    def _layout(self) -> dict[str, tuple[str, int, str]]:
        return {name: (arr, col, unit) for name, arr, col, unit in signal_layout(
            self.x.shape[1], self.held_reference.size, self.u.shape[1], self.e.shape[1])}

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the recorded signals, ``"t"`` first (see :func:`signal_layout`)."""
        return ("t",) + tuple(self._layout())

    @property
    def units(self) -> dict[str, str]:
        """Unit of each signal of :attr:`names` (SI; ``"1"``: dimensionless)."""
        return {"t": "s", **{k: v[2] for k, v in self._layout().items()}}

    def signal(self, name: str) -> np.ndarray:
        """One recorded signal by name, shape ``(N,)`` (a view into ``x``, ``r``, ``u`` or ``e``).

        Raises
        ------
        KeyError
            For an unknown name, with the known ones.

        For example ``res.signal("z")`` is the altitude (m, ``res.units["z"]``) of a quadrotor
        run, ``res.signal("thrust")`` its collective thrust command (N).
        """
        if name == "t":
            return self.t
        layout = self._layout()
        if name not in layout:
            raise KeyError(f"no signal {name!r} in this {self.plant} run (known: "
                           f"{', '.join(self.names)})")
        arr, col, _ = layout[name]
        return getattr(self, arr)[:, col]

    def to_frame(self):
        """The run as a :class:`pandas.DataFrame`: one row per recorded sample, indexed by
        ``t`` (s), one column per signal of :attr:`names`; ``df.attrs`` holds ``units``,
        ``controller``, ``plant``, ``outcome`` and ``seed``.  Needs pandas (not a dependency
        of blfquad: ``pip install pandas``)."""
        try:
            import pandas as pd
        except ImportError as err:  # pragma: no cover - depends on the environment
            from ..config import MissingExtra

            raise MissingExtra("SimResult.to_frame needs pandas, which blfquad does not install: "
                              "pip install pandas (or use to_parquet, which needs only pyarrow)"
                              ) from err
        layout = self._layout()
        df = pd.DataFrame({k: getattr(self, a)[:, c] for k, (a, c, _) in layout.items()},
                          index=pd.Index(self.t, name="t"))
        df.attrs.update(units=self.units, controller=self.controller, plant=self.plant,
                        outcome=str(self.outcome), seed=self.seed)
        return df

    def to_arrow(self):
        """The run as a :class:`pyarrow.Table` (column ``t`` then every signal; each field's
        metadata holds its ``unit``, the schema's ``controller``, ``plant``, ``outcome``,
        ``seed``)."""
        import pyarrow as pa

        units = self.units
        fields = [pa.field(k, pa.float64(), metadata={"unit": units[k]}) for k in self.names]
        meta = {"controller": self.controller, "plant": self.plant,
                "outcome": str(self.outcome), "seed": "" if self.seed is None else str(self.seed)}
        cols = [pa.array(np.asarray(self.signal(k), dtype=float)) for k in self.names]
        return pa.Table.from_arrays(cols, schema=pa.schema(fields, metadata=meta))

    def to_parquet(self, path) -> None:
        """Write :meth:`to_arrow` to a Parquet file at ``path`` atomically (pyarrow is a
        dependency); :class:`~blfquad.atomic.TargetError` if ``path`` is not a regular file
        blfquad may replace."""
        import pyarrow.parquet as pq

        from ..atomic import atomic_write

        table = self.to_arrow()
        atomic_write(Path(path), lambda tmp: pq.write_table(table, tmp))


def run_ended(result) -> bool:
    """:attr:`SimResult.ended` of anything with ``stopped_at`` (a result or a stand-in)."""
    return result.stopped_at is not None


def run_lost(result) -> bool:
    """:attr:`SimResult.lost` of anything with ``outcome`` and ``stopped_at``."""
    kind = result.outcome.kind
    return kind.loses_vehicle or (kind is OutcomeKind.COLLIDED and run_ended(result))


def run_flown_span(result, horizon: float) -> float:
    """:meth:`SimResult.flown_span` of anything with ``stopped_at``, against ``horizon`` (s)."""
    return float(result.stopped_at) if run_ended(result) else float(horizon)


@dataclass(frozen=True)
class BatchResult:
    """Many runs of the same set-up: arrays gain a leading batch axis ``B`` (even for B = 1).

    Runs that ended early are padded with NaN after their last sample, so every array has the
    same ``N``; ``outcomes[b]`` says how run ``b`` ended.  ``r`` (B, N, nr) is evaluated from
    the runs' :class:`HeldReference` on first access, then kept.
    """

    t: np.ndarray  # (N,)
    x: np.ndarray  # (B, N, nx)
    u: np.ndarray  # (B, N, nu)
    e: np.ndarray  # (B, N, ne)
    outcomes: list
    time_outside: np.ndarray  # (B, ne)
    peak_ratio: np.ndarray  # (B, ne)
    runs: list  # the SimResult of each run

    @classmethod
    def stack(cls, runs: list[SimResult]) -> BatchResult:
        if not runs:
            raise ValueError("a batch needs at least one run")
        n = max(r.n for r in runs)
        longest = max(runs, key=lambda r: r.n)

        def pad(a):
            out = np.full((n,) + a.shape[1:], np.nan)
            out[: a.shape[0]] = a
            return out

        return cls(
            t=longest.t.copy(),
            x=np.stack([pad(r.x) for r in runs]),
            u=np.stack([pad(r.u) for r in runs]),
            e=np.stack([pad(r.e) for r in runs]),
            outcomes=[r.outcome for r in runs],
            time_outside=np.stack([r.time_outside for r in runs]),
            peak_ratio=np.stack([r.peak_ratio for r in runs]),
            runs=list(runs),
        )

    @functools.cached_property
    def r(self) -> np.ndarray:
        """References held by the controllers, shape (B, N, nr), NaN after a run's end."""
        size = self.runs[0].held_reference.size
        out = np.full((len(self.runs), self.t.shape[0], size), np.nan)
        for b, run in enumerate(self.runs):
            out[b, :run.n] = run.held_reference.values()
        return out
