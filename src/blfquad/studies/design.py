"""Design a mission's robust laws before flight (issue #23): ``ε_p``, ``ε_q`` from the hover model.

:func:`design_mission` reads from a loaded mission what a user knows before flying — the
vehicle file, the mass range over the payload phases, the Assumption-2 nominal model
(:func:`assumption2_nominal`), the control and sensor rates, the
mocap latency, the bounds and disturbance bounds in each controller's gains — and applies the
rule of :func:`blfquad.controllers.design.design` to every robust law.  It returns the overrides
in the form :func:`~blfquad.studies.load_mission` takes, a table and a TOML file of them.
Nothing here comes from a flight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# the loop model's verdict lives in analysis (the pre-flight check uses it); re-exported here
from ..analysis.loop import MODE_NAMES, mission_fast, mission_payload_transitions, mission_timing
from ..atomic import atomic_write_text
from ..background import one_blas_thread
from ..controllers import registry
from ..controllers.design import DEFAULT_MARGIN, DesignResult, design
from ..controllers.robust import RobustLaw
from .controllers import build_controller


def _harmonic(a: float, b: float) -> float:
    """The ``m̄`` minimising ``max(|m̄/a − 1|, |m̄/b − 1|)``."""
    return 2.0 * a * b / (a + b)


def assumption2_nominal(mission) -> tuple[float, tuple[float, float, float]]:
    """Nominal mass (kg) and diagonal inertia (kg·m²) by the thesis's Assumption-2 remark ("one
    can design m̄ from (mass)"): the value that makes the largest ``|m̄/m − 1|`` over the
    mission's payload phases smallest, the harmonic mean of the lightest and heaviest mass, and
    the same per axis for the phases' inertias about the centre of mass (mass to 4 decimals,
    inertia to 5 decimals or 3 significant digits, whichever keeps more)."""
    phases = mission.payload_phases()
    masses = [cfg.total_mass() for _, _, cfg in phases]
    inertias = np.array([np.diag(cfg.inertia_about_com()) for _, _, cfg in phases])
    mass = _harmonic(min(masses), max(masses))
    lo, hi = inertias.min(0), inertias.max(0)
    ixx, iyy, izz = (_round_inertia(float(_harmonic(lo[i], hi[i]))) for i in range(3))
    return round(mass, 4), (ixx, iyy, izz)


def _round_inertia(j: float) -> float:
    """``j`` (kg·m²) to 5 decimals, or to 3 significant digits where 5 decimals keep fewer (below
    10⁻³ kg·m²: a Crazyflie's 1.68e-5 would otherwise become 2e-5)."""
    if j <= 0 or not math.isfinite(j):
        return j
    return round(j, max(5, 2 - math.floor(math.log10(j))))


@dataclass(frozen=True)
class MissionDisturbance:
    """The external force and moment a mission's flight meets, bounded before flight.

    Attributes
    ----------
    force : float
        Largest ``‖F_drag + F_ext‖`` over the reference, the payload phases and the winds, N.
    moment : float
        Largest ``‖c × T e3‖ + ‖M_drag‖`` over the same, N·m (the carried payloads' weight
        moment about O and the rotors' drag moment about the centre of mass).
    payload_moment : float
        The weight-moment part alone (its largest value), N·m.
    where_force, where_moment : str
        The phase, time and wind where each is largest.
    """

    force: float
    moment: float
    payload_moment: float
    where_force: str
    where_moment: str


def _com_offsets(com_offset) -> list[np.ndarray]:
    """The corners of the ``((dx_lo, dx_hi), (dy_lo, dy_hi))`` box (m), as 3-vectors."""
    if com_offset is None:
        return [np.zeros(3)]
    (xl, xh), (yl, yh) = ((float(a), float(b)) for a, b in com_offset)
    if not all(np.isfinite([xl, xh, yl, yh])) or xl > xh or yl > yh:
        raise ValueError(f"com_offset must be ((dx_lo, dx_hi), (dy_lo, dy_hi)) in m with lo <= hi,"
                         f" got {com_offset!r}")
    return [np.array([x, y, 0.0]) for x in (xl, xh) for y in (yl, yh)]


def _winds_stated(v, wind_speed: float | None) -> list[np.ndarray]:
    """Winds of speed ``wind_speed`` (m/s): against the horizontal velocity ``v`` (the largest
    airspeed) and from eight compass directions (the drag moment's direction matters)."""
    if wind_speed is None:
        return []
    W = float(wind_speed)
    out = [np.array([W * np.cos(a), W * np.sin(a), 0.0])
           for a in np.linspace(0.0, 2 * np.pi, 8, endpoint=False)]
    h = np.array([v[0], v[1], 0.0])
    n = float(np.linalg.norm(h))
    if n > 0:
        out.append(-W * h / n)
    return out


def mission_disturbance(mission, payload_scale=None, com_offset=None,
                        wind_speed: float | None = None, rate: float = 2.0) -> MissionDisturbance:
    """Bound the external force ``‖d_p‖`` (N) and moment ``‖d_q‖`` (N·m) of ``mission`` from
    what a user states before flying (docs/design.md, "Disturbance bounds").

    Along the reference sampled at ``rate`` Hz, in every payload phase and every wind the
    mission states (its mean, each gust, push or force fault:
    :func:`~blfquad.analysis.feasibility.stated_winds`) and, with ``wind_speed``, a wind of that
    speed from any direction:

    * force: ``‖F_drag + F_ext‖``, the rotors' H-force
      (:func:`~blfquad.analysis.feasibility.rotor_drag`) plus the stated external force;
    * moment: ``‖c × T e3‖``, the moment about O of the thrust that holds the composite centre
      of mass ``c`` (:func:`~blfquad.analysis.feasibility.required_wrench`; at hover
      ``T = m g`` and ``m c = Σ m_p c_p``, so it is ``g ‖Σ m_p (c_p,x, c_p,y)‖``, a carried
      payload's weight moment), plus the norm of the rotors' drag moment about ``c``.

    Parameters
    ----------
    mission : Mission
    payload_scale : (float, float), optional
        The payloads' masses known to within this factor (as in :func:`design_mission`).
    com_offset : ((float, float), (float, float)), optional
        ``((dx_lo, dx_hi), (dy_lo, dy_hi))``, m: every payload's centre of mass may be offset
        by up to this from the mission's (body x, y).  The moment is convex in the offset, so
        the box's corners bound it.
    wind_speed : float, optional
        The strongest wind (mean plus gust) the user expects beyond the mission's own, m/s.
    rate : float
        Reference samples per second, Hz.
    """
    from dataclasses import replace as _replace

    from .. import layout as L
    from ..analysis.feasibility import required_wrench, rotor_drag, stated_winds

    duration = float(mission.spec.duration)
    ts = np.arange(0.0, duration + 1e-9, 1.0 / float(rate))
    refs = mission.reference.evaluate(ts)
    best = dict(force=(0.0, "none"), moment=(0.0, "none"), payload=(0.0, "none"))

    def keep(key, value, where):
        if value > best[key][0]:
            best[key] = (float(value), where)

    for a, b, cfg0 in mission.payload_phases():
        sel = [j for j, t in enumerate(ts) if a <= t <= b]
        for s in (1.0, *_payload_scales(payload_scale)):
            for dc in _com_offsets(com_offset) if cfg0.payloads else [np.zeros(3)]:
                sc = _scaled(cfg0, s)
                cfg = _replace(sc, payloads=tuple(
                    _replace(p, com=tuple(float(x) for x in np.asarray(p.com, float) + dc))
                    for p in sc.payloads))
                winds = stated_winds(mission, cfg)
                for j in sel:
                    r = refs[j]
                    pairs = winds + [(w, np.zeros(3)) for w in
                                     _winds_stated(r[L.QR_VEL], wind_speed)]
                    for wind, fext in pairs:
                        force, mom = rotor_drag(cfg, r[L.QR_VEL], wind)
                        hold = float(np.linalg.norm(required_wrench(cfg, r, wind, fext)[1:3]))
                        where = (f"{cfg.total_mass():.3g} kg at t = {ts[j]:g} s, wind "
                                 f"{float(np.linalg.norm(wind)):.3g} m/s")
                        keep("force", float(np.linalg.norm(force + np.asarray(fext, float))),
                             where)
                        keep("moment", hold + float(np.linalg.norm(mom)), where)
                        keep("payload", hold, where)
    return MissionDisturbance(best["force"][0], best["moment"][0], best["payload"][0],
                              best["force"][1], best["moment"][1])


@dataclass(frozen=True)
class MissionDesign:
    """The designed robust laws of one mission.

    Attributes
    ----------
    mission : str
        The mission's name.
    nominal : dict
        ``{"mass": m̄ (kg), "inertia": [J̄_x, J̄_y, J̄_z] (kg·m²)}`` (Assumption-2 rule).
    masses : tuple of float
        The true masses over the payload phases, kg.
    control_rate, sensor_rate : int
        Hz, as modelled.
    latency : float
        s.
    margin : float
        The requested gain margin.
    results : dict
        Controller name -> :class:`~blfquad.controllers.design.DesignResult`.
    notes : tuple of str
        What the model takes from the mission, and what it leaves out.
    """

    mission: str
    nominal: dict
    masses: tuple
    control_rate: int
    sensor_rate: int
    latency: float
    margin: float
    results: dict
    notes: tuple = field(default_factory=tuple)
    noise: dict = field(default_factory=dict)

    def overrides(self) -> dict:
        """``{"nominal": {...}, "gains": {name: {"eps_p": ..., "eps_q": ...}}}`` for
        :func:`~blfquad.studies.load_mission` (a law without the robust input gets no
        ``ε``)."""
        gains = {}
        for name, res in self.results.items():
            g = {k: _plain(v) for k, v in res.gains.items() if k not in ("mass", "inertia")}
            if g:
                gains[name] = g
        return {"nominal": dict(self.nominal), "gains": gains}

    def rows(self) -> list[dict]:
        """One row per controller: ``controller, eps_p (m/s), eps_q (rad/s), G_max (1/s),
        G_star (1/s), margin, spectral_radius, inner_margin``."""
        out = []
        for name, r in self.results.items():
            out.append(dict(controller=name, eps_p=r.gains.get("eps_p", math.nan),
                            eps_q=r.gains.get("eps_q", math.nan), G_max=r.G_max,
                            G_star=r.G_star, margin=r.margin,
                            spectral_radius=r.spectral_radius, inner_margin=r.inner_margin))
        return out

    def text(self) -> str:
        """The table and the notes, for a terminal."""
        lines = [f"design of {self.mission!r}: m̄ = {self.nominal['mass']:g} kg, J̄ = diag("
                 + ", ".join(f"{v:g}" for v in self.nominal["inertia"]) + ") kg·m², masses "
                 + ", ".join(f"{m:.4g}" for m in self.masses) + f" kg, control {self.control_rate}"
                 f" Hz, sensor {self.sensor_rate} Hz, latency {self.latency * 1e3:g} ms, "
                 f"margin {self.margin:g}",
                 f"{'controller':<16}{'ε_p m/s':>9}{'ε_q rad/s':>10}{'G_max':>8}{'G*':>8}"
                 f"{'margin':>8}{'ρ(Φ)':>8}{'inner GM':>9}"]
        for r in self.rows():
            lines.append(f"{r['controller']:<16}{r['eps_p']:>9.4g}{r['eps_q']:>10.4g}"
                         f"{r['G_max']:>8.2f}{r['G_star']:>8.2f}{r['margin']:>8.2f}"
                         f"{r['spectral_radius']:>8.4f}{r['inner_margin']:>9.2f}")
        for name, r in self.results.items():
            for n in r.notes:
                lines.append(f"  {name}: {n}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def write_overrides(self, path: str | Path) -> Path:
        """Write :meth:`overrides` as a TOML file (atomically); returns the path."""
        return write_toml(path, self.overrides())


def write_toml(path: str | Path, data: dict) -> Path:
    """Write a nested dict of numbers, strings, booleans and lists as a TOML file (atomically,
    :func:`toml_text`); returns the path."""
    return atomic_write_text(path, toml_text(data))


def mission_noise(mission):
    """``(noise, fast, axes)``: the mission's sensor noise as :func:`noise_rows` models it, or
    None without noise.

    The tray's ``onboard`` architecture: its estimator stack
    (:class:`~blfquad.controllers.design.OnboardNoise`, attitude fresh at each tick; the x and
    z loops).  A waypoint mission's state sensor with some ``[sensor]`` noise
    (:class:`~blfquad.controllers.design.StateNoise`, every state sampled at the sensor rate;
    the x, z and yaw loops).  Anything else (no sensor, a noiseless one, the tray's ``mocap``
    architecture: its finite-difference velocity is not modelled): None.
    """
    from ..controllers.design import OnboardNoise, StateNoise
    from ..sensors.state import QuadrotorSensor
    sensor = mission.sensor()
    fast = mission_fast(mission)
    if fast == "attitude":
        return OnboardNoise.of(sensor, getattr(mission, "reference", None)), fast, ("x", "z")
    if isinstance(sensor, QuadrotorSensor) and fast == "none":
        nz = StateNoise.of(sensor, mission_timing(mission)[0])
        return (nz, fast, ("x", "z", "yaw")) if nz.noisy else None
    return None


def noise_rows(mission, gains, mode: str, masses, duration: float | None = None) -> list[dict]:
    """The noise condition of a law with ``gains`` on ``mission``: per mass, loop and barriered
    error the predicted RMS ``σ`` (:func:`~blfquad.controllers.design.noise_response` on the
    noise of :func:`mission_noise`), the hover offset ``μ``, the bound ``k``, the headroom
    ``(k − |μ|)/σ`` and the expected exceedances over the mission
    (:func:`~blfquad.controllers.design.expected_exceedances`).  ``[]`` for a mission without
    modelled sensor noise.  The x loop stands for y (its mirror)."""
    from ..controllers.design import expected_exceedances, loop_model, noise_response
    found = mission_noise(mission)
    if found is None:
        return []
    nz, fast, axes = found
    fc = mission_timing(mission)[0]
    T = float(mission.spec.duration if duration is None else duration)
    # the bounds of the second surfaces, k_2 = k_v + Λ1 k (per axis)
    k2p = [v + lam * k for v, lam, k in zip(gains.velocity_bound, gains.lambda1_p,
                                            gains.position_bound)]
    k2q = [v + lam * k for v, lam, k in zip(gains.attitude_rate_bound, gains.lambda1_q,
                                            gains.attitude_bound)]
    rows = []
    for m in masses:
        for ax in axes:
            lm = loop_model(mission.vehicle, gains, mode, m, ax, fc, fast=fast)
            r = noise_response(lm, fc, nz)
            # the x loop's attitude is pitch (index 1); y mirrors x
            if ax == "x":
                bounds = [gains.position_bound[0], k2p[0], gains.attitude_bound[1], k2q[1]]
                means = [0.0] * 4
            elif ax == "z":
                bounds = [gains.position_bound[2], k2p[2]]
                means = [lm.hover.z, gains.lambda1_p[2] * lm.hover.z]
            else:
                bounds, means = [gains.attitude_bound[2], k2q[2]], [0.0, 0.0]
            for name, sg, nu, k, mu in zip(r.errors, r.rms, r.rate, bounds, means):
                rows.append(dict(mass=float(m), loop=ax, error=name, sigma=float(sg),
                                 mean=float(mu), bound=float(k),
                                 headroom=(float((k - abs(mu)) / sg) if sg > 0 else
                                           math.inf) if np.isfinite(sg) else math.nan,
                                 exceedances=expected_exceedances(sg, nu, k, mu, T)))
    return rows


@one_blas_thread()  # one scope for the design and the noise rows
def design_mission(mission, controllers=None, margin: float = DEFAULT_MARGIN,
                   motor_scale: float = 1.0, payload_scale=None, com_offset=None,
                   wind_speed: float | None = None,
                   disturbance: bool | MissionDisturbance = False) -> MissionDesign:
    """Design every robust law of ``mission`` before flight.

    Parameters
    ----------
    mission : Mission
        From :func:`blfquad.studies.load_mission`.
    controllers : sequence of str, optional
        Names to design (each a robust law); default every robust law of the registry
        (:data:`~blfquad.controllers.registry.QUADROTOR_CONTROLLERS`).
    margin : float
        Gain margin required (default 2, 6 dB; see :func:`~blfquad.controllers.design.design`).
    motor_scale : float
        Factor on the vehicle's motor time constants (default 1: the vehicle file's).
    payload_scale : (float, float), optional
        ``(lo, hi)``: the payloads' masses are known only to within this factor of the
        mission's (e.g. ``(0.5, 1.5)``); the masses of step 2 and the payload steps of step 3
        of the rule are taken at ``lo``, 1 and ``hi``.  ``m̄`` stays the mission's (the
        Assumption-2 rule on its nominal payloads).  Default: the mission's payloads only.
    com_offset : ((float, float), (float, float)), optional
        ``((dx_lo, dx_hi), (dy_lo, dy_hi))``, m: the payloads' centres of mass known to within
        this offset (body x, y) of the mission's; enters the disturbance bounds only.
    wind_speed : float, optional
        The strongest wind (mean plus gust) the user expects beyond the mission's, m/s.
    disturbance : bool or MissionDisturbance
        Step 0 of the rule: raise ``disturbance_p``, ``disturbance_q`` to the mission's bounds
        (True: :func:`mission_disturbance` with ``payload_scale``, ``com_offset`` and
        ``wind_speed``; or bounds computed apart, e.g. over a wider payload range than the
        masses of steps 1–3).  Default False: the printed values, as the designed reading
        (:mod:`blfquad.studies.readings`) flies them.

    Raises
    ------
    ValueError
        A named controller that is unknown or not a robust law.
    """
    robust = [n for n, c in registry.QUADROTOR_CONTROLLERS.items() if issubclass(c, RobustLaw)]
    names = list(robust if controllers is None else controllers)
    for n in names:
        if n not in robust:
            raise ValueError(f"controllers: {n!r} is not a robust law (robust laws: {robust})")
    m_bar, J_bar = assumption2_nominal(mission)
    phases = mission.payload_phases()
    seen: dict[float, np.ndarray] = {}
    for _, _, cfg in phases:
        seen.setdefault(round(cfg.total_mass(), 9), np.diag(cfg.inertia_about_com()).copy())
    scales = _payload_scales(payload_scale)
    for s in scales:  # the payload range: inertias scale with the payloads' masses
        for _, _, cfg in phases:
            sc = _scaled(cfg, s)
            seen.setdefault(round(sc.total_mass(), 9), np.diag(sc.inertia_about_com()).copy())
    masses = tuple(sorted(seen))
    inertias = [seen[m] for m in masses]
    steps = [tr for s in (1.0, *scales) for tr in mission_payload_transitions(mission, s)]
    fc, fs, lat, notes = mission_timing(mission)
    fast = mission_fast(mission)
    dist = None
    if disturbance is not False:
        md = (disturbance if isinstance(disturbance, MissionDisturbance) else
              mission_disturbance(mission, payload_scale, com_offset, wind_speed))
        dist = (md.force, md.moment)
        notes.append(f"disturbance bounds of the mission: ‖d_p‖ ≤ {md.force:.3g} N "
                     f"({md.where_force}), ‖d_q‖ ≤ {md.moment:.3g} N·m ({md.where_moment}; "
                     f"payload weight moment {md.payload_moment:.3g} N·m)")
    notes.append("the rotor geometry and the hub height are the airframe's without payload "
                 "(a payload's centre-of-mass shift is left out); the payloads' inertia is in")
    results: dict[str, DesignResult] = {}
    done: dict[str, DesignResult] = {}  # laws that share a mode and gains share a design
    for name in names:
        ctrl = build_controller(mission, name)
        if not isinstance(ctrl, RobustLaw):  # the registry said so; this keeps the types honest
            raise ValueError(f"controllers: {name!r} is not a robust law")
        key = repr((int(ctrl.mode), bool(ctrl.robust), sorted(ctrl.gains.__dict__.items())))
        if key in done:
            results[name] = done[key]
            continue
        results[name] = done[key] = design(
            mission.vehicle, masses, m_bar, J_bar, fc, sensor_rate=fs, latency=lat,
            base_gains=ctrl.gains, mode=MODE_NAMES[int(ctrl.mode)], margin=margin,
            robust=bool(ctrl.robust), motor_scale=motor_scale, inertias=inertias, fast=fast,
            payload_steps=steps or None, disturbance=dist)
    from ..controllers.design import NOISE_BUDGET
    noise = {}
    for name, res in results.items():
        law = build_controller(mission, name)
        if not isinstance(law, RobustLaw):
            continue
        rows = noise_rows(mission, res.robust_gains(law.gains), MODE_NAMES[int(law.mode)],
                          masses)
        if not rows:
            continue
        noise[name] = rows
        total = sum(r["exceedances"] for r in rows)
        w = min(rows, key=lambda r: -1.0 if math.isnan(r["headroom"]) else r["headroom"])
        notes.append(f"{name}: noise condition {'met' if total <= NOISE_BUDGET else 'NOT met'}: "
                     f"expected exceedances per flight {total:.2g} (budget {NOISE_BUDGET:g}); "
                     f"least headroom {w['headroom']:.3g} σ on {w['error']} of the {w['loop']} "
                     f"loop at {w['mass']:g} kg (σ = {w['sigma']:.3g}, bound {w['bound']:.3g})")
    return MissionDesign(mission=str(mission.spec.name), nominal={"mass": m_bar,
                         "inertia": [float(v) for v in J_bar]}, masses=masses,
                         control_rate=fc, sensor_rate=fs, latency=lat, margin=float(margin),
                         results=results, notes=tuple(notes), noise=noise)


def _payload_scales(payload_scale) -> tuple:
    """``(lo, hi)`` of :func:`design_mission` checked (empty without it)."""
    if payload_scale is None:
        return ()
    lo, hi = (float(x) for x in payload_scale)
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= hi):
        raise ValueError(f"payload_scale must be (lo, hi) with 0 < lo <= hi, got {payload_scale!r}")
    return (lo, hi)


def _scaled(cfg, scale: float):
    """``cfg`` with every payload's mass and inertia × ``scale`` (as the campaigns scale them)."""
    from dataclasses import replace as _replace
    return _replace(cfg, payloads=tuple(
        _replace(p, mass=p.mass * scale, inertia=tuple(np.asarray(p.inertia, float) * scale))
        for p in cfg.payloads))


# --------------------------------------------------------------------------------------------
# a small TOML writer (the project reads TOML with tomllib; tomli_w is not a dependency)
# --------------------------------------------------------------------------------------------
def _plain(v):
    """A gain as TOML and JSON take it: floats (and lists of them), not NumPy scalars."""
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_plain(x) for x in v]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    return float(v) if isinstance(v, (int, float, np.number)) else v


def _key(k: str) -> str:
    s = str(k)
    if s and all(c.isalnum() and c.isascii() or c in "_-" for c in s):
        return s
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _value(v) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if math.isnan(f):
            return "nan"
        if math.isinf(f):
            return "inf" if f > 0 else "-inf"
        return repr(f)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"toml_text: cannot write a value of type {type(v).__name__}: {v!r}")


def toml_text(data: dict) -> str:
    """TOML text of a nested dict of numbers, strings, booleans and lists (tables for dicts).

    Raises
    ------
    TypeError
        For any other value (named with its type).
    """
    out: list[str] = []

    def table(d: dict, path: list[str]):
        scalars = [(k, v) for k, v in d.items() if not isinstance(v, dict)]
        subs = [(k, v) for k, v in d.items() if isinstance(v, dict)]
        if path and (scalars or not subs):
            out.append("[" + ".".join(_key(p) for p in path) + "]")
        for k, v in scalars:
            out.append(f"{_key(k)} = {_value(v)}")
        if scalars:
            out.append("")
        for k, v in subs:
            table(v, path + [str(k)])

    table(data, [])
    return "\n".join(out).rstrip() + "\n"
