"""Dryden atmospheric turbulence: low-altitude intensities and scales, exact discrete filters.

The model is the Dryden form of MIL-F-8785C (*Flying Qualities of Piloted Airplanes*, 1980,
§3.7, atmospheric disturbances) as repeated in MIL-HDBK-1797 (1997): the turbulence velocity is a
frozen random field carried past the vehicle at the speed ``V`` (Taylor's hypothesis), with the
spatial power spectral densities (one-sided, spatial frequency ``Ω`` rad/m)::

    Φ_u(Ω) = σ_u² (2 L_u / π) / (1 + (L_u Ω)²)
    Φ_v(Ω) = σ_v² (L_v / π) (1 + 3 (L_v Ω)²) / (1 + (L_v Ω)²)²
    Φ_w(Ω) = σ_w² (L_w / π) (1 + 3 (L_w Ω)²) / (1 + (L_w Ω)²)²

and ``Φ(ω) = Φ(Ω = ω / V) / V`` in time (ω rad/s).  Below 1000 ft (the low-altitude model), with
the altitude ``h`` in feet::

    L_w = h,   L_u = L_v = h / (0.177 + 0.000823 h)^1.2           (ft)
    σ_w = 0.1 W20,   σ_u / σ_w = σ_v / σ_w = 1 / (0.177 + 0.000823 h)^0.4

where ``W20`` is the wind speed at 20 ft (6.1 m); the specification's "light", "moderate" and
"severe" turbulence are ``W20`` = 15, 30 and 45 knots (:data:`INTENSITIES`).  These are
MIL-F-8785C's forms: MIL-HDBK-1797 writes the same spectra with ``L_w = h / 2`` and
``L_v = L_u / 2`` and a ``2 L`` in the formulas, which is the same process.

Choices made here (``docs/world.md`` says why):

- **Axes.**  ``u`` is horizontal along ``heading`` (the mean wind's direction; world x without
  one), ``v`` horizontal to its left, ``w`` up; the table holds their world-frame (ENU) sum.
- **Altitude.**  ``h`` is held at 10 ft (3.048 m) below it, since ``L_w = h`` and the time
  constants vanish on the ground; above 1000 ft (304.8 m) the low-altitude model does not apply
  and :class:`Dryden` refuses it.
- **Speed.**  ``V`` (``airspeed``) is what turns the spatial field into a time signal; missions
  pass the mean wind speed plus the vehicle's mean ground speed (:func:`advection_speed`).  It is
  held at :data:`MIN_AIRSPEED` (1 m/s) below it: a hovering vehicle in still air would otherwise
  see a frozen field that never changes (Taylor's hypothesis fails there; 1 m/s is the speed
  ``goromal/wind-dynamics`` assumes for small vehicles).
- **Generation.**  Each axis is the exact discretisation of its shaping filter (first order for
  ``u``, second order for ``v`` and ``w``; :meth:`Dryden.discretisation`) driven by unit white
  noise and started in its stationary distribution, so the samples have exactly the continuous
  process's covariance at every lag.  The table's rate is :data:`SAMPLES_PER_TAU` samples per
  shortest time constant ``L_w / V`` (:attr:`Dryden.rate`); the plant interpolates it linearly.
- **Noise.**  The draws come from the run's seed through their own stream
  (:func:`turbulence_rng`, ``SeedSequence(seed, spawn_key=(2,))``), so adding turbulence leaves
  the sensor noise (``default_rng(seed)``) and campaign parameter draws (``spawn_key=(1, …)``)
  untouched.

The plant reads the table as a tail of its parameter vector (:func:`append_turbulence`, fields
``turb_*`` of ``layout.QUAD_PARAMS``): ``wind(t) = wind + turbulence(t)`` enters the rotor drag,
the rolling moment and the body drag through the airspeed, like the mean wind.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import layout as L

#: m per ft
FOOT = 0.3048
#: m/s per knot
KNOT = 1852.0 / 3600.0
#: W20 (wind at 20 ft, m/s) of MIL-F-8785C's low-altitude "light", "moderate", "severe"
INTENSITIES = {"light": 15.0 * KNOT, "moderate": 30.0 * KNOT, "severe": 45.0 * KNOT}
#: the altitude (m) below which the scales are those of 10 ft, and the top of the low-altitude model
MIN_ALTITUDE = 10.0 * FOOT
MAX_ALTITUDE = 1000.0 * FOOT
#: the slowest advection speed ``V``, m/s (hover; see the module docstring)
MIN_AIRSPEED = 1.0
#: table rows per shortest time constant of the three filters
SAMPLES_PER_TAU = 20
#: ``SeedSequence`` spawn key of the turbulence's noise stream under a run's seed
TURBULENCE_STREAM = 2

_START, _RATE, _ROWS, _T0 = L.QP_TURB_START, L.QP_TURB_RATE, L.QP_TURB_ROWS, L.QP_TURB_T0
_HEADER = (_START, _RATE, _ROWS, _T0)


def _finite(name: str, value, low: float, *, strict: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not math.isfinite(v) or v < low or (strict and v == low):
        rel = ">" if strict else ">="
        raise ValueError(f"Dryden.{name} must be a finite number {rel} {low:g}, got {value!r}")
    return v


def advection_speed(mean_wind, ground_speed: float = 0.0) -> float:
    """The speed ``V`` (m/s) that carries the frozen field past the vehicle: ``|mean wind| +
    ground_speed``, at least :data:`MIN_AIRSPEED`.

    Parameters
    ----------
    mean_wind : array_like, shape (3,)
        Mean wind, world frame, m/s.
    ground_speed : float
        The vehicle's nominal (mean) ground speed, m/s: e.g. its path length over its duration.

    Notes
    -----
    The sum bounds the airspeed's magnitude from above (triangle inequality); it is exact for a
    vehicle flying into the wind and for hover in a steady wind.
    """
    w = np.asarray(mean_wind, float).reshape(3)
    return max(float(np.linalg.norm(w)) + float(ground_speed), MIN_AIRSPEED)


def heading_of(mean_wind) -> float:
    """Direction (rad, from world x towards y) of the mean wind's horizontal part, 0 without
    one: the direction of the turbulence's ``u`` axis."""
    w = np.asarray(mean_wind, float).reshape(3)
    if w[0] == 0.0 and w[1] == 0.0:
        return 0.0
    return float(math.atan2(w[1], w[0]))


def turbulence_rng(seed: int | None) -> np.random.Generator:
    """The turbulence's generator under a run's ``seed``: ``SeedSequence(seed,
    spawn_key=(TURBULENCE_STREAM,))`` (None: fresh entropy, as for the sensor noise)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(TURBULENCE_STREAM,)))


@dataclass(frozen=True)
class Dryden:
    """Low-altitude Dryden turbulence (MIL-F-8785C) for one flight.

    Parameters
    ----------
    w20 : float
        Wind speed at 20 ft (6.1 m), m/s, >= 0 (:data:`INTENSITIES` for the named levels).
        0: no turbulence.
    altitude : float
        Flight height above ground, m, in (0, 304.8] (held at 3.048 m below it).
    airspeed : float
        The speed ``V`` at which the field passes the vehicle, m/s (held at
        :data:`MIN_AIRSPEED` below it; :func:`advection_speed`).
    heading : float, default 0.0
        Direction of the ``u`` axis, rad from world x towards world y (the mean wind's).

    Examples
    --------
    >>> d = Dryden.of_intensity("moderate", altitude=2.0, airspeed=3.0)
    >>> round(d.sigma[2], 3), d.rate
    (1.543, 20)
    """

    w20: float
    altitude: float
    airspeed: float
    heading: float = 0.0

    def __post_init__(self):
        put = object.__setattr__
        put(self, "w20", _finite("w20", self.w20, 0.0))
        put(self, "altitude", _finite("altitude", self.altitude, 0.0, strict=True))
        if self.altitude > MAX_ALTITUDE:
            raise ValueError(f"Dryden.altitude must be at most {MAX_ALTITUDE:g} m (1000 ft, the "
                             f"low-altitude model), got {self.altitude!r}")
        put(self, "airspeed", _finite("airspeed", self.airspeed, 0.0))
        h = self.heading
        if not isinstance(h, (int, float)) or not math.isfinite(h):
            raise ValueError(f"Dryden.heading must be a finite angle in rad, got {h!r}")
        put(self, "heading", float(h))

    @classmethod
    def of_intensity(cls, intensity: str, altitude: float, airspeed: float,
                     heading: float = 0.0) -> Dryden:
        """The turbulence of a named level (``"light"``, ``"moderate"``, ``"severe"``)."""
        if intensity not in INTENSITIES:
            raise ValueError(f"turbulence intensity must be one of {sorted(INTENSITIES)}, got "
                             f"{intensity!r}")
        return cls(INTENSITIES[intensity], altitude, airspeed, heading)

    # --- the model's numbers ------------------------------------------------------------
    @property
    def speed(self) -> float:
        """``V`` as used, m/s: ``airspeed`` held at :data:`MIN_AIRSPEED`."""
        return max(self.airspeed, MIN_AIRSPEED)

    @property
    def height(self) -> float:
        """``h`` as used, m: ``altitude`` held at :data:`MIN_ALTITUDE`."""
        return max(self.altitude, MIN_ALTITUDE)

    @property
    def lengths(self) -> tuple[float, float, float]:
        """Scale lengths ``(L_u, L_v, L_w)``, m."""
        h = self.height / FOOT
        lu = h / (0.177 + 0.000823 * h) ** 1.2 * FOOT
        return lu, lu, h * FOOT

    @property
    def sigma(self) -> tuple[float, float, float]:
        """Intensities ``(σ_u, σ_v, σ_w)``, m/s."""
        h = self.height / FOOT
        sw = 0.1 * self.w20
        su = sw / (0.177 + 0.000823 * h) ** 0.4
        return su, su, sw

    @property
    def time_constants(self) -> tuple[float, float, float]:
        """``L / V`` per axis, s."""
        v = self.speed
        lu, lv, lw = self.lengths
        return lu / v, lv / v, lw / v

    @property
    def rate(self) -> int:
        """Rows per second of the table, Hz: :data:`SAMPLES_PER_TAU` per shortest time
        constant, rounded up."""
        return int(math.ceil(SAMPLES_PER_TAU / min(self.time_constants) - 1e-9))

    def rows(self, duration: float) -> int:
        """Rows of a table covering ``duration`` s (one past its end)."""
        return int(math.floor(duration * self.rate + 1e-9)) + 2

    def psd(self, f) -> np.ndarray:
        """The Dryden one-sided PSDs in time, (m/s)²/Hz, at frequencies ``f`` (Hz), shape
        ``(len(f), 3)`` for ``u, v, w``: ``2π Φ(ω = 2π f)``."""
        f = np.asarray(f, float).reshape(-1)
        out = np.empty((f.shape[0], 3))
        for k, (s, tau) in enumerate(zip(self.sigma, self.time_constants)):
            x2 = (2.0 * np.pi * f * tau) ** 2
            if k == 0:
                phi = s * s * (2.0 * tau / np.pi) / (1.0 + x2)
            else:
                phi = s * s * (tau / np.pi) * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2
            out[:, k] = 2.0 * np.pi * phi
        return out

    # --- generation ---------------------------------------------------------------------
    def discretisation(self) -> dict[str, np.ndarray]:
        """The exact discrete filters at :attr:`rate`, per axis.

        Returns
        -------
        dict
            ``"u"``: ``(a, b)``, the AR(1) ``u' = a u + b n`` (``a = exp(-Δ/T_u)``,
            ``b = σ_u sqrt(1 - a²)``); ``"v"`` and ``"w"``: ``Phi`` (2, 2), ``Lq`` (2, 2) the
            lower Cholesky factor of the step's noise covariance, ``C`` (2,) the output row and
            ``P`` (2, 2) the stationary state covariance, of ``x' = Phi x + Lq n``, ``y = C x``:
            the state space ``A = [[0, 1], [-1/T², -2/T]]``, ``B = (0, 1)``,
            ``C = (1/T², √3/T)`` of ``(1 + √3 T s) / (1 + T s)²`` driven by white noise of
            two-sided intensity ``σ² T`` (output variance σ²), ``Phi = exp(A Δ)`` and the step's
            covariance ``P - Phi P Phiᵀ``.
        """
        dt = 1.0 / self.rate
        su, sv, sw = self.sigma
        tu, tv, tw = self.time_constants
        a = math.exp(-dt / tu)
        out: dict = {"u": np.array([a, su * math.sqrt(1.0 - a * a)])}
        for name, s, tau in (("v", sv, tv), ("w", sw, tw)):
            A = np.array([[0.0, 1.0], [-1.0 / tau**2, -2.0 / tau]])
            lam = -1.0 / tau  # a double eigenvalue: exp(A dt) = e^(λ dt) (I + (A - λ I) dt)
            phi = math.exp(lam * dt) * (np.eye(2) + (A - lam * np.eye(2)) * dt)
            Q = np.array([[0.0, 0.0], [0.0, s * s * tau]])
            K = np.kron(np.eye(2), A) + np.kron(A, np.eye(2))  # A P + P Aᵀ = -Q, vec'd
            P = np.linalg.solve(K, -Q.reshape(-1)).reshape(2, 2)
            P = 0.5 * (P + P.T)
            Qd = P - phi @ P @ phi.T
            Qd = 0.5 * (Qd + Qd.T)
            out[name + "_Phi"] = phi
            out[name + "_Lq"] = np.linalg.cholesky(Qd) if s > 0 else np.zeros((2, 2))
            out[name + "_C"] = np.array([1.0 / tau**2, math.sqrt(3.0) / tau])
            out[name + "_P"] = P
        return out

    def table(self, rng: np.random.Generator, duration: float) -> np.ndarray:
        """Turbulence velocities of one flight, world frame (ENU), m/s.

        Parameters
        ----------
        rng : numpy.random.Generator
            The run's turbulence stream (:func:`turbulence_rng`).
        duration : float
            s covered (the table has :meth:`rows` rows at :attr:`rate` Hz from the start).

        Returns
        -------
        ndarray, shape (rows, 3)
            Row ``k`` is the turbulence at ``t0 + k / rate``.  The draws are prefix-consistent:
            a longer table from the same generator state starts with the same rows.
        """
        duration = _finite("duration", duration, 0.0)
        n = self.rows(duration)
        d = self.discretisation()
        z0 = rng.standard_normal(5)
        noise = rng.standard_normal((n - 1, 5))
        # the stationary start: u ~ N(0, σ_u²), each 2-state filter ~ N(0, P)
        start = [self.sigma[0] * z0[:1]]
        for name, s, z in (("v", self.sigma[1], z0[1:3]), ("w", self.sigma[2], z0[3:5])):
            lp = np.linalg.cholesky(d[name + "_P"]) if s > 0 else np.zeros((2, 2))
            start.append(lp @ z)
        x0 = np.concatenate(start)
        out = np.empty((n, 3))
        _fill_table(noise, d["u"], d["v_Phi"], d["v_Lq"], d["v_C"], d["w_Phi"], d["w_Lq"],
                    d["w_C"], x0, math.cos(self.heading), math.sin(self.heading), out)
        return out

    def attach(self, pp: np.ndarray, seed: int | None, t0: float, duration: float) -> np.ndarray:
        """``pp`` with this flight's table appended (:func:`append_turbulence`), drawn from
        :func:`turbulence_rng` of ``seed``; ``pp`` itself when ``w20`` is 0."""
        if self.w20 == 0.0:
            return pp
        return append_turbulence(pp, self.table(turbulence_rng(seed), duration), self.rate, t0)

    @staticmethod
    def carry(event_params: np.ndarray, pp: np.ndarray) -> np.ndarray:
        """Event parameter rows (the plant's fixed part, ``(E, P)``) with ``pp``'s turbulence
        header, so that an event keeps the table (:func:`carry_turbulence`)."""
        return carry_turbulence(event_params, pp)


@njit(cache=True)
def _fill_table(noise, ab_u, phi_v, lq_v, c_v, phi_w, lq_w, c_w, x0, ch, sh, out):
    """Run the three discrete filters over ``noise`` (rows - 1, 5) from the state ``x0`` (5,:
    u, then v's and w's two states) and write ``(u, v, w)`` rotated by the heading (cos ``ch``,
    sin ``sh``) into ``out`` (rows, 3); ``ab_u`` is u's AR(1) ``(a, b)``."""
    xu, v1, v2, w1, w2 = x0
    a_u, b_u = ab_u
    n = out.shape[0]
    for k in range(n):
        v = c_v[0] * v1 + c_v[1] * v2
        out[k, 0] = ch * xu - sh * v
        out[k, 1] = sh * xu + ch * v
        out[k, 2] = c_w[0] * w1 + c_w[1] * w2
        if k == n - 1:
            break
        xu = a_u * xu + b_u * noise[k, 0]
        n1, n2 = noise[k, 1], noise[k, 2]
        v1, v2 = (phi_v[0, 0] * v1 + phi_v[0, 1] * v2 + lq_v[0, 0] * n1,
                  phi_v[1, 0] * v1 + phi_v[1, 1] * v2 + lq_v[1, 0] * n1 + lq_v[1, 1] * n2)
        n1, n2 = noise[k, 3], noise[k, 4]
        w1, w2 = (phi_w[0, 0] * w1 + phi_w[0, 1] * w2 + lq_w[0, 0] * n1,
                  phi_w[1, 0] * w1 + phi_w[1, 1] * w2 + lq_w[1, 0] * n1 + lq_w[1, 1] * n2)


def append_turbulence(pp, table, rate: float, t0: float) -> np.ndarray:
    """A new parameter vector: ``pp`` with ``table`` appended as its tail and the ``turb_*``
    header set (``turb_start`` = ``len(pp)``).

    Parameters
    ----------
    pp : array_like, shape (P,)
        A plant's fixed parameters, starting with ``layout.QUAD_PARAMS`` (a plant whose own
        fields follow it appends the table after them); its ``turb_start`` must be 0.
    table : array_like, shape (rows, 3)
        Turbulence velocities, world frame, m/s, row ``k`` at ``t0 + k / rate``.
    rate : float
        Rows per second, Hz, > 0.
    t0 : float
        Time of the first row, s.

    Returns
    -------
    ndarray, shape (P + 3 rows,)
    """
    pp = np.asarray(pp, float)
    if pp.ndim != 1 or pp.shape[0] < L.QP_N:
        raise ValueError(f"append_turbulence: pp must be a plant parameter vector of at least "
                         f"{L.QP_N} floats (layout.QUAD_PARAMS), got shape {pp.shape}")
    if pp[_START] != 0.0:
        raise ValueError(f"append_turbulence: pp already has a turbulence table (turb_start = "
                         f"{pp[_START]:g})")
    table = np.asarray(table, float)
    if table.ndim != 2 or table.shape[1] != 3 or table.shape[0] < 1:
        raise ValueError(f"append_turbulence: table must have shape (rows >= 1, 3), got "
                         f"{table.shape}")
    if not np.all(np.isfinite(table)):
        raise ValueError("append_turbulence: table must be finite")
    rate = float(rate)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f"append_turbulence: rate must be a finite number > 0 Hz, got {rate!r}")
    if not math.isfinite(float(t0)):
        raise ValueError(f"append_turbulence: t0 must be finite, got {t0!r}")
    out = np.concatenate([pp, table.reshape(-1)])
    out[_START] = float(pp.shape[0])
    out[_RATE] = rate
    out[_ROWS] = float(table.shape[0])
    out[_T0] = float(t0)
    return out


def carry_turbulence(event_params, pp) -> np.ndarray:
    """``event_params`` (E, P_fixed) with the ``turb_*`` header of ``pp`` in every row: the
    engine replaces the first ``P_fixed`` entries of the parameter vector at each event, so the
    table (after them) survives and the header keeps pointing at it."""
    rows = np.array(event_params, float, copy=True)
    for i in _HEADER:
        rows[:, i] = pp[i]
    return rows


@njit(cache=True, inline="always")
def turbulence_at(t, pp):
    """The turbulence velocity at ``t`` (s), world frame m/s, of the table in ``pp``: linear
    interpolation between rows, the first row before ``turb_t0`` and the last after the end.
    Call only when ``pp[turb_start] != 0``."""
    start = int(pp[_START])
    n = int(pp[_ROWS])
    s = (t - pp[_T0]) * pp[_RATE]
    if s <= 0.0:
        k = start
        return pp[k], pp[k + 1], pp[k + 2]
    if s >= n - 1:
        k = start + 3 * (n - 1)
        return pp[k], pp[k + 1], pp[k + 2]
    i = int(s)
    f = s - i
    k = start + 3 * i
    g = 1.0 - f
    return (g * pp[k] + f * pp[k + 3], g * pp[k + 1] + f * pp[k + 4],
            g * pp[k + 2] + f * pp[k + 5])
