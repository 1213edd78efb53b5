"""The thesis's claims, one line each, with a verdict computed from our run.

Each study of the thesis (chapter 2: manipulator, symmetric and asymmetric bounds; chapter 3:
pipe and ring scenarios; chapter 4: the tray experiment) makes a few qualitative claims in its
text.  :func:`manipulator_claims` and :func:`mission_claims` state them and decide each from
the numbers of *our* run, with the number that decides it.  Verdicts are ``holds``, ``does not
hold``, ``partly`` or ``not tested``.

Which part of a flight can decide a claim
-----------------------------------------
:func:`flight_span` says how much of a flight is usable, by the outcome rule of
:class:`blfquad.sim.result.OutcomeKind` / :class:`~blfquad.sim.result.SimResult` (``ended``,
``lost``, ``flown_span``): the flight's data reach ``Span.end`` s, its horizon was
``Span.horizon`` s and the thesis flew ``Span.thesis`` s.  A flight *ended* when the engine stopped
it before its horizon (a BLF law leaving its bound, a crash, a non-finite state or command); a
*quick* run covers only part of the thesis's mission.  From that:

* "keeps the errors inside their bounds" (for all t): a bound reached in the flown span decides
  it (does not hold); so does an end by leaving a bound or a lost vehicle (a crash --
  ``crashed``: ground contact, the world box, non-physical speeds --, a collision that ended the
  flight, a non-finite state or command).  It holds only over a flight that covered the thesis's
  whole horizon.  Any other short span (a quick horizon, an infeasible start) decides nothing:
  not tested.
* "SMC violates the bounds (in a window)" (there exists t): a violation seen in the window decides
  it (holds); "no violation" needs the flight to reach the window's end.
* RMS comparisons are made only over the thesis's horizon, with every flight concerned having
  flown all of it; otherwise not tested.
* "lands on its drop point": each controller's flight must reach the release.
* "passes through the pipes/rings": a contact seen, a crash or a lost vehicle decides it for that
  controller (it did not pass); a clean passage needs the thesis's whole horizon.

A claim is graded (holds / partly / does not hold) only when every part of it is decided; a
part the run cannot decide makes the claim **not tested**, with the reason (the end time, the
horizon) in its evidence.  A controller left out with ``--controllers`` is not tested either.

The thesis's numbers come from Gazebo/RotorS and a real vehicle, ours from this project's
simulator; a verdict says what our run shows, nothing about the thesis's experiment.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from functools import cache
from importlib import resources

import numpy as np

from .. import layout as L
from ..report.content import FAILS, HOLDS, PARTLY, UNTESTED, Verdict  # what a claim says
from ..sim.result import run_ended, run_flown_span, run_lost

AXES = ("x", "y", "z", "phi", "theta", "psi")

#: Seconds after a release over which the altitude transient is measured (the default ``window``
#: of :func:`blfquad.analysis.missions.drop_transient`).
RELEASE_WINDOW = 10.0
_TOL = 1e-6


# --- the usable span of a flight -------------------------------------------------------------
@dataclass(frozen=True)
class Span:
    """Which part of a flight a claim can use.

    Attributes
    ----------
    end : float
        The flight reached this time, s (its outcome time when it stopped early).
    horizon : float
        The run's horizon, s (shortened by ``--quick``).
    thesis : float
        The horizon the thesis flew for this study, s.
    kind : str
        ``outcome.kind.value``.
    ended : bool
        The flight stopped before its horizon (``SimResult.ended``).
    message : str
        The outcome's message.
    lost : bool
        The vehicle was lost (``SimResult.lost``): after it the flight decides "keeps the errors
        inside" and "passes through" for that controller.
    """

    end: float
    horizon: float
    thesis: float
    kind: str
    ended: bool
    message: str = ""
    lost: bool = False

    @property
    def left_bound(self) -> bool:
        """The flight stopped because an error reached its bound (a BLF law is undefined there)."""
        return self.ended and self.kind == "bound violated"

    @property
    def infeasible(self) -> bool:
        return self.kind == "infeasible start"

    def covers(self, t: float) -> bool:
        """The flight reached time ``t`` (s) within its horizon."""
        return self.end >= t - _TOL

    @property
    def full(self) -> bool:
        """The flight covered the thesis's whole horizon."""
        return self.covers(self.thesis)

    @property
    def like_for_like(self) -> bool:
        """Flew exactly the thesis's horizon: its RMS and peaks compare with the thesis's."""
        return self.full and not self.ended and abs(self.horizon - self.thesis) <= _TOL

    def outcome_text(self) -> str:
        """``"bound violated: phi left its bounds …"``."""
        return f"{self.kind}: {self.message}" if self.message else self.kind

    def stop_text(self) -> str:
        """``"ended at t = 0.53 s (bound violated)"``; ``""`` for a flight that did not end."""
        return f"ended at t = {self.end:.2f} s ({self.kind})" if self.ended else ""

    def short_of(self, who: str, t: float | None = None) -> str:
        """Why ``who``'s flight does not reach ``t`` (default: the thesis's horizon); ``""`` if
        it does."""
        t = self.thesis if t is None else float(t)
        if self.covers(t):
            return ""
        if self.ended:
            return f"{who} {self.stop_text()}, before {t:g} s"
        if abs(t - self.thesis) <= _TOL:
            return f"the run covers {self.horizon:g} s of the thesis's {self.thesis:g} s"
        return (f"the run's horizon ({self.horizon:g} s of the thesis's {self.thesis:g} s) ends "
                f"before {t:g} s")


def flight_span(result, horizon: float, thesis: float | None = None) -> Span:
    """The usable span of a run: the outcome rule (:mod:`blfquad.sim.result`) that every claim
    applies.

    Parameters
    ----------
    result : SimResult
        Reads ``outcome`` (``kind``, ``message``) and ``stopped_at`` (the engine's end).
    horizon : float
        The run's horizon, s.
    thesis : float, optional
        The horizon the thesis flew, s (default ``horizon``).

    A run *ended* when the engine stopped it early; its end is then where it stopped (otherwise
    ``horizon``).  Kinds that do not stop a flight (a bound violated by a controller that flies
    on, a contact) keep their first-event time in ``outcome.time``, which is why the engine's
    end, not that time, decides "ended".
    """
    oc = result.outcome
    return Span(end=run_flown_span(result, horizon), horizon=float(horizon),
                thesis=float(horizon if thesis is None else thesis), kind=oc.kind.value,
                ended=run_ended(result), message=str(getattr(oc, "message", "")),
                lost=run_lost(result))


@cache
def thesis_horizon(study: str) -> float | None:
    """The horizon the thesis flew for ``study`` (``pipe``, ``ring``, ``tray``), s.

    The thesis's figures and tables of these studies span the whole mission, whose length is the
    packaged scenario file's ``duration``; ``None`` for a study without one.
    """
    try:
        text = (resources.files("blfquad.scenarios") / "data" / f"{study}.toml").read_text(
            encoding="utf-8")
    except (FileNotFoundError, OSError, TypeError, ValueError):
        return None
    d = tomllib.loads(text).get("duration")
    return float(d) if isinstance(d, (int, float)) else None


def usable_span(report, flight) -> Span:
    """:func:`flight_span` of a mission flight against the mission's and the thesis's horizons."""
    horizon = float(report.mission.spec.duration)
    th = thesis_horizon(report.mission.name)
    return flight_span(flight.result, horizon, horizon if th is None else th)


# Each part of a claim is decided True / False or left None (the span cannot decide it).
def _inside_part(span: Span, violated: bool) -> bool | None:
    """'errors stay inside' over the mission (for all t); a start outside the bounds is outside
    the claim's premise."""
    if span.infeasible:
        return None
    if violated:
        return False
    if span.lost or span.left_bound:
        return False
    return True if span.full else None


def _seen_part(span: Span, seen: bool, t1: float) -> bool | None:
    """'a violation happens by t1' (there exists t); not from a start already outside."""
    if span.infeasible:
        return None
    if seen:
        return True
    return False if span.covers(t1) else None


def _passes_part(span: Span, hit: bool) -> bool | None:
    """'passes through the obstacles cleanly' over the mission."""
    if hit or span.lost:
        return False
    return True if span.full else None


def _verdict(claim: str, parts: list[tuple[bool | None, bool]], evidence: str, src: str,
             why: list[str], short: str = "", number: str = "") -> Verdict:
    """Grade ``parts`` (``(decided, wanted)`` pairs); any undecided part: not tested, ``why``.
    ``short``, ``number``: the claim's and its deciding number's few words (the front page's);
    a not-tested verdict's number is its reason."""
    if not parts or any(p is None for p, _ in parts):
        reasons = "; ".join(dict.fromkeys(w for w in why if w)) or "nothing to decide it"
        return Verdict(claim, UNTESTED, reasons + (f" (so far: {evidence})" if evidence else ""),
                       src, short, reasons)
    n_ok = sum(p == want for p, want in parts)
    return Verdict(claim, _grade(n_ok, len(parts)), evidence, src, short, number)


def _grade(n_ok: int, n: int) -> str:
    return HOLDS if n_ok == n else FAILS if n_ok == 0 else PARTLY


# --- chapter 2: manipulator ------------------------------------------------------------------
def _worst(run) -> tuple[float, str]:
    m = max(run.metrics, key=lambda m: m.peak_ratio)
    return float(m.peak_ratio), m.name


def _manip_run(study, prefix):
    return next((r for r in study.runs if r.label.startswith(prefix)), None)


def _left(run) -> bool:
    return any(m.left_bounds for m in run.metrics)


def manipulator_claims(study, gains=None) -> list[Verdict]:
    """Claims of chapter 2 for a :class:`~blfquad.studies.manipulator.StudyResult`.

    The thesis prints no horizon for these simulations, so the study's own horizon is the one a
    run must cover.

    Parameters
    ----------
    study : StudyResult
        The symmetric or asymmetric BLF-versus-PID study.
    gains : StudyResult, optional
        The gain study (asymmetric case): every BLF gain pair must stay inside the bounds.
    """
    src = "ch. 2, simulation results"
    kind = "asymmetric" if study.name.endswith("asym") else "symmetric"
    out = []
    blf, pid = _manip_run(study, "BLF"), _manip_run(study, "PID")
    claim = f"the BLF keeps both joint errors inside the {kind} bounds"
    short = "BLF inside the bounds"
    if blf is None:
        out.append(Verdict(claim, UNTESTED, "no BLF run", src, short))
    else:
        span = flight_span(blf.result, study.duration)
        ratio, joint = _worst(blf)
        ev = (f"largest |e|/bound = {ratio:.3f} ({joint}) over {span.end:g} s"
              + (f"; {span.outcome_text()}" if span.kind != "completed" else ""))
        why = [f"BLF {span.stop_text()}: {span.message}" if span.ended else span.short_of("BLF")]
        out.append(_verdict(claim, [(_inside_part(span, _left(blf)), True)], ev, src, why,
                            short, f"largest |e|/bound {ratio:.2f}, {joint}"))
    claim = "the similarly tuned PID violates the bounds"
    short = "PID leaves the bounds"
    if pid is None:
        out.append(Verdict(claim, UNTESTED, "no PID run", src, short))
    else:
        span = flight_span(pid.result, study.duration)
        ratio, joint = _worst(pid)
        ev = f"PID largest |e|/bound = {ratio:.3f} ({joint}); >= 1 means a violation"
        out.append(_verdict(claim, [(_seen_part(span, _left(pid), span.horizon), True)], ev,
                            src, [span.short_of("PID")], short,
                            f"PID largest |e|/bound {ratio:.2f}, {joint}"))
    if gains is not None:
        claim = "with every (K1, K2) pair of the gain study the errors obey the bounds regardless"
        blfs = [r for r in gains.runs if r.label.startswith("BLF")]
        spans = [flight_span(r.result, gains.duration) for r in blfs]
        parts = [(_inside_part(s, _left(r)), True) for r, s in zip(blfs, spans)]
        inside = [r for r, (p, _) in zip(blfs, parts) if p]
        worst = max((_worst(r)[0] for r in blfs), default=float("nan"))
        ev = (f"{len(inside)} of {len(blfs)} gain pairs stay inside; largest |e|/bound = "
              f"{worst:.3f}")
        why = [s.stop_text() and f"{r.label} {s.stop_text()}: {s.message}" or
               s.short_of(r.label) for r, s, (p, _) in zip(blfs, spans, parts) if p is None]
        out.append(_verdict(claim, parts, ev, "ch. 2, gain study", why or ["no BLF run"],
                            "every gain pair inside",
                            f"{len(inside)} of {len(blfs)} inside, largest |e|/bound {worst:.2f}"))
    return out


# --- chapters 3 and 4: missions --------------------------------------------------------------
def _flight(report, name):
    return next((f for f in report.flights if f.controller == name), None)


def _ratios(flight) -> np.ndarray:
    """Largest |e|/bound per component (six), from the engine's counters."""
    return np.asarray([m.peak_ratio for m in flight.metrics], float)


def _window_ratio(flight, bounds, comps, t0, t1) -> tuple[float, int]:
    """Largest |e|/bound of components ``comps`` recorded in ``[t0, t1]`` and the worst one."""
    res = flight.result
    if not res.n:
        return float("nan"), -1
    t = np.asarray(res.t, float)
    sel = (t >= t0) & (t <= t1)
    if not np.any(sel):
        return float("nan"), -1
    lo, hi = (np.asarray(b, float) for b in bounds)
    e = np.asarray(res.e, float)[sel][:, list(comps)]
    r = np.where(e >= 0, e / hi[list(comps)], e / lo[list(comps)])
    worst = np.nanmax(r, axis=0)
    k = int(np.nanargmax(worst))
    return float(worst[k]), int(comps[k])


def _first_beyond(flight, bounds, comp, t0, t1) -> float | None:
    """First recorded time in ``[t0, t1]`` at which component ``comp`` is on or past its bound."""
    res = flight.result
    if not res.n:
        return None
    t = np.asarray(res.t, float)
    lo, hi = (np.asarray(b, float)[comp] for b in bounds)
    e = np.asarray(res.e, float)[:, comp]
    idx = np.nonzero((t >= t0) & (t <= t1) & ((e >= hi) | (e <= lo)))[0]
    return float(t[idx[0]]) if idx.size else None


def _missing(names) -> str:
    return "not run: " + ", ".join(names)


def _absent(claim, src, short="", **flights) -> Verdict | None:
    """A not-tested verdict naming the controllers that were not run, or None if all were."""
    gone = [n for n, f in flights.items() if f is None]
    return Verdict(claim, UNTESTED, _missing(gone), src, short) if gone else None


def _stays_inside(report, proposed, comps, what, src) -> Verdict:
    f = _flight(report, proposed)
    claim = f"the proposed controller ({proposed}) keeps the {what} errors inside their bounds"
    short = f"{proposed} inside its {what} bounds"
    if f is None:
        return Verdict(claim, UNTESTED, _missing([proposed]), src, short)
    span = usable_span(report, f)
    r = _ratios(f)[list(comps)]
    k = int(np.argmax(r))
    ev = (f"largest |e|/bound = {r[k]:.3f} ({AXES[comps[k]]}); flew {span.end:.2f} of "
          f"{span.horizon:g} s")
    if span.ended or span.lost:
        ev += f" ({span.outcome_text()})"
    part = _inside_part(span, bool(r[k] >= 1.0))
    why = [span.short_of(proposed)]
    if span.infeasible:
        why = [f"{proposed}: {span.kind} (the theorem assumes a start inside the bounds)"]
    elif span.ended and part is None:
        why = [f"{proposed} {span.stop_text()}: inside up to then"]
    number = (f"{span.kind} at {span.end:.2f} s, " if span.ended or span.lost else "") + (
        f"largest |e|/bound {r[k]:.2f}, {AXES[comps[k]]}")
    return _verdict(claim, [(part, True)], ev, src, why, short, number)


def _smc_breaks(report, comps, claim, src, window=None) -> Verdict:
    """'SMC violates the bounds of ``comps``' (in ``window`` = (t0, t1), s, else the mission)."""
    f = _flight(report, "smc")
    short = (f"SMC leaves its {'/'.join(AXES[i] for i in comps)} bound"
             + ("s" if len(comps) > 1 else "") + (" while carrying" if window else ""))
    if f is None:
        return Verdict(claim, UNTESTED, _missing(["smc"]), src, short)
    span = usable_span(report, f)
    bounds = report.mission.bounds
    if window is None:
        t0, t1 = 0.0, span.thesis
        ratios = [(i, _ratios(f)[i]) for i in comps]
        where = ""
    else:
        t0, t1 = float(window[0]), min(float(window[1]), span.thesis)
        if not span.covers(t0):
            return Verdict(claim, UNTESTED, span.short_of("SMC", t0), src, short,
                           span.short_of("SMC", t0))
        ratios = [(i, _window_ratio(f, bounds, [i], t0, t1)[0]) for i in comps]
        where = f" in {t0:g}-{min(t1, span.end):g} s"
    parts, texts = [], []
    for i, r in ratios:
        seen = bool(r >= 1.0)
        parts.append((_seen_part(span, seen, t1), True))
        first = _first_beyond(f, bounds, i, t0, t1) if seen else None
        texts.append(f"{AXES[i]} {r:.2f}" + (f" (first at {first:.1f} s)" if first is not None
                                             else ""))
    ev = "SMC |e|/bound" + where + ": " + ", ".join(texts)
    number = "|e|/bound " + ", ".join(f"{AXES[i]} {r:.2f}" for i, r in ratios)
    return _verdict(claim, parts, ev, src, [span.short_of("SMC", t1)], short, number)


def _smc_attitude(report, proposed, src) -> Verdict:
    claim = ("SMC stays inside the attitude bounds but with larger attitude errors than the "
             "proposed controller")
    short = f"SMC inside its attitude bounds with larger errors than {proposed}"
    f, p = _flight(report, "smc"), _flight(report, proposed)
    gone = _absent(claim, src, short, smc=f, **{proposed: p})
    if gone:
        return gone
    sf, sp = usable_span(report, f), usable_span(report, p)
    r = _ratios(f)[3:6]
    inside = _inside_part(sf, bool(np.max(r) >= 1.0))
    rs = [m.rms for m in f.metrics[3:6]]
    rp = [m.rms for m in p.metrics[3:6]]
    larger = (sum(a > b for a, b in zip(rs, rp)) == 3 if sf.like_for_like and sp.like_for_like
              else None)
    ev = f"SMC attitude |e|/bound max {np.max(r):.2f}"
    if larger is not None:
        ev += (f"; RMS SMC vs {proposed} "
               + ", ".join(f"{a} {x:.2f}/{y:.2f} deg" for a, x, y in zip(AXES[3:], rs, rp)))
    why = [sf.short_of("SMC"), sp.short_of(proposed)]
    if larger is None:
        why.append("the RMS comparison needs both flights over the thesis's whole horizon")
    number = f"SMC attitude |e|/bound {np.max(r):.2f}" + (
        "" if larger is None else f", larger RMS on {sum(a > b for a, b in zip(rs, rp))} of 3")
    return _verdict(claim, [(inside, True), (larger, True)], ev, src, why, short, number)


def _rms_lower(report, proposed, src) -> Verdict:
    claim = f"the proposed controller ({proposed}) has lower RMS errors than SMC on every axis"
    short = f"{proposed} lower RMS than SMC"
    f, p = _flight(report, "smc"), _flight(report, proposed)
    gone = _absent(claim, src, short, smc=f, **{proposed: p})
    if gone:
        return gone
    sf, sp = usable_span(report, f), usable_span(report, p)
    if not (sf.like_for_like and sp.like_for_like):
        why = [sp.short_of(proposed) or sp.stop_text() and f"{proposed} {sp.stop_text()}",
               sf.short_of("smc") or sf.stop_text() and f"smc {sf.stop_text()}",
               "the RMS over part of the mission is not the mission's RMS"]
        return _verdict(claim, [(None, True)], "", src, why, short)
    lower = [a for a, ms, mp in zip(AXES, f.metrics, p.metrics) if mp.rms < ms.rms]
    ev = f"lower on {len(lower)} of 6 axes ({', '.join(lower) or 'none'})"
    return Verdict(claim, _grade(len(lower), 6), ev, src, short, f"lower on {len(lower)} of 6")


def _drop_claim(report, proposed, payload, src, where="on its drop point") -> Verdict:
    claim = f"{payload} lands {where} with the proposed controller but not with SMC"
    short = f"{payload} on target with {proposed} but not SMC"
    plan = next((p for p in report.mission.payloads if p.payload.name == payload), None)
    if plan is None or plan.drop_time is None:
        return Verdict(claim, UNTESTED, f"no release of {payload} in this scenario", src, short)
    td = float(plan.drop_time)
    if report.mission.spec.duration < td:
        reason = (f"the horizon ({report.mission.spec.duration:g} s) ends before the release "
                  f"at {td:g} s")
        return Verdict(claim, UNTESTED, reason, src, short, reason)
    parts: list[tuple[bool | None, bool]] = []  # (decided, wanted)
    texts: list[str] = []
    why: list[str] = []
    misses: list[str] = []
    for name, want in ((proposed, True), ("smc", False)):
        f = _flight(report, name)
        if f is None:
            parts.append((None, want))
            why.append(f"{name} not run")
            continue
        span = usable_span(report, f)
        d = next((d for d in f.drops if d.target == payload), None)
        if d is not None:
            hit = bool(d.hit)
            texts.append(f"{name} miss {d.miss_distance:.3f} m ({'on' if hit else 'off'} target)")
            misses.append(f"{name} {d.miss_distance:.2f} m")
        elif span.covers(td):  # flew past the release with no landing: released below the surface
            hit = False
            texts.append(f"{name} flew past the release at {td:g} s but {payload} has no landing")
            misses.append(f"{name}: no landing")
        else:
            hit = None
            why.append(span.short_of(name, td) + " (the release)")
        parts.append((hit, want))
    return _verdict(claim, parts, "; ".join(texts), src, why, short,
                    "miss " + ", ".join(misses))


def _passes(report, proposed, kinds, src) -> Verdict:
    claim = (f"the vehicle passes through the {kinds} with the proposed controller, not with "
             "SMC")
    short = f"through the {kinds} with {proposed} but not SMC"
    hits: list[str] = []
    parts: list[tuple[bool | None, bool]] = []  # (decided, wanted)
    texts: list[str] = []
    why: list[str] = []
    for name, want in ((proposed, True), ("smc", False)):
        f = _flight(report, name)
        if f is None:
            parts.append((None, want))
            why.append(f"{name} not run")
            continue
        span = usable_span(report, f)
        part = _passes_part(span, bool(f.hit_obstacles))
        parts.append((part, want))
        cl = min((v for k, v in f.min_clearance.items() if k != "ground"), default=float("nan"))
        hits.append(f"{name} {', '.join(f.hit_obstacles) or 'none'}")
        texts.append(f"{name}: min clearance {cl:.3f} m, hit {', '.join(f.hit_obstacles) or 'none'}"
                     + (f", {span.stop_text()}" if span.ended else "")
                     + (f" ({span.kind})" if span.lost and not span.ended else ""))
        if part is None:
            why.append(span.short_of(name))
    return _verdict(claim, parts, "; ".join(texts), src, why, short, "hit " + ", ".join(hits))


def _altitude_at_release(report, proposed, src) -> Verdict:
    claim = "SMC climbs sharply at the release while the proposed controller holds altitude"
    short = f"SMC climbs at the release while {proposed} holds altitude"
    f, p = _flight(report, "smc"), _flight(report, proposed)
    gone = _absent(claim, src, short, smc=f, **{proposed: p})
    if gone:
        return gone
    if not report.mission.payloads or report.mission.payloads[0].drop_time is None:
        return Verdict(claim, UNTESTED, "no release in this scenario", src, short)
    plan = report.mission.payloads[0]
    name, td = plan.payload.name, float(plan.drop_time)
    t1 = td + RELEASE_WINDOW
    zb = float(report.mission.bounds[1][2])
    parts: list[tuple[bool | None, bool]] = []  # (decided, wanted)
    texts: list[str] = []
    why: list[str] = []
    for who, fl, climbs in (("SMC", f, True), (proposed, p, False)):
        span = usable_span(report, fl)
        tr = fl.drop_transient.get(name)
        if tr is None or not span.covers(td):
            parts.append((None, True))
            why.append(span.short_of(who, td) + " (the release)")
            continue
        exc = float(tr["max_excursion"])  # z - z_d: positive is above the reference
        big = bool(exc >= zb) if climbs else bool(abs(exc) >= zb)
        texts.append(f"{who} {exc:+.3f} m")
        if climbs:  # 'SMC climbs': seen, or the window flown without it
            parts.append((_seen_part(span, big, t1), True))
        else:  # 'holds altitude' over the window after the release
            parts.append((False if big else True if span.covers(t1) else None, True))
        if parts[-1][0] is None:
            why.append(span.short_of(who, t1) + f" ({RELEASE_WINDOW:g} s after the release)")
    ev = ("largest altitude error after the release: " + ", ".join(texts)
          + f" (z bound {zb:g} m)") if texts else ""
    return _verdict(claim, parts, ev, src, why, short,
                    "altitude error " + ", ".join(texts) + f", bound {zb:g} m")


def _rates_inside(report, prop, src) -> Verdict | None:
    p = _flight(report, prop)
    if p is None or not p.rate_metrics:
        return None
    claim = (f"the proposed controller ({prop}) keeps the velocity and attitude-rate errors "
             "inside their bounds")
    span = usable_span(report, p)
    t_out = max(m["time_outside"] for m in p.rate_metrics)
    measured = bool(np.isfinite(t_out))
    ev = (f"time beyond the rate bounds {t_out:.3f} s over {span.end:.2f} s flown" if measured
          else f"flew {span.end:.2f} s ({span.outcome_text()}): too short to measure rates")
    if span.ended and not measured:
        ev = f"{prop} {span.stop_text()}: {p.result.outcome.message}"
    part = _inside_part(span, measured and t_out > 0)
    return _verdict(claim, [(part, True)], ev, src, [span.short_of(prop)],
                    f"{prop} inside its rate bounds",
                    f"{t_out:.3f} s beyond them" if measured else ev)


#: The thesis's non-robust counterpart of each proposed law (its footnote, chapter 4).
NOMINAL_OF = {"rsb": "blf-nominal", "fsblf": "fsblf-nominal"}


def _peak_moment(flight) -> float:
    """Largest commanded body moment ‖(M_x, M_y, M_z)‖ recorded, N·m."""
    u = np.asarray(flight.result.u, float)
    return float(np.max(np.linalg.norm(u[:, L.QU_MOMENT], axis=1))) if u.size else float("nan")


def _footnote(report, prop: str, src: str) -> Verdict:
    """The footnote of chapter 4: a BLF law without the robust term is not robust to the payload
    changes and disturbances; its errors approach the bounds with high inputs, or it crashes.

    Decided on the non-robust law's own flight against the proposed law's: it holds where the
    non-robust flight leaves a bound or is lost while the proposed law flies on past that time
    (if both stop there, the run cannot isolate what the robust term buys: not tested); where
    the non-robust law flies the whole horizon inside, it holds only if its largest |e|/bound
    *and* its peak body moment exceed the proposed law's over the same whole horizon (partly if
    one does), and does not hold otherwise."""
    nom = NOMINAL_OF.get(prop, "")
    claim = (f"without the robust term ({nom}) the errors approach the bounds with high inputs, "
             f"or the vehicle crashes, under the payload changes and disturbances")
    short = f"{nom} (no robust term) nears its bounds or crashes"
    fn, fp = _flight(report, nom), _flight(report, prop)
    if fn is None:
        return Verdict(claim, UNTESTED, f"not run: {nom}", src, short, f"not run: {nom}")
    sn = usable_span(report, fn)
    rn, mn = float(np.max(_ratios(fn))), _peak_moment(fn)
    ev = f"{nom}: largest |e|/bound {rn:.3f}, peak moment {mn:.3g} N·m"
    number = (f"{nom} {sn.kind} at {sn.end:.2f} s, " if sn.ended or sn.lost else f"{nom} ") + (
        f"largest |e|/bound {rn:.2f}")
    if sn.lost or sn.left_bound or rn >= 1.0:
        ev += f"; {sn.outcome_text()}"
        sp = None if fp is None else usable_span(report, fp)
        if sp is not None and sp.end > sn.end + _TOL:
            return Verdict(claim, HOLDS, ev, src, short, number)
        why = (f"not run: {prop}" if sp is None else
               f"{prop} {sp.stop_text() or 'ended'} too, no later than {nom}: the run cannot "
               f"isolate what the robust term buys")
        return _verdict(claim, [(None, True)], ev, src, [why], short)
    if not sn.full:
        return _verdict(claim, [(None, True)], ev, src, [sn.short_of(nom)], short)
    if fp is None or not usable_span(report, fp).full:
        why = "not run" if fp is None else usable_span(report, fp).stop_text()
        return Verdict(claim, FAILS, ev + f" over the whole mission, inside every bound "
                       f"({prop} {why})", src, short, number + ", inside every bound")
    rp, mp = float(np.max(_ratios(fp))), _peak_moment(fp)
    n_ok = int(rn > rp) + int(mn > mp)
    ev += f"; {prop}: {rp:.3f}, {mp:.3g} N·m"
    return Verdict(claim, _grade(n_ok, 2), ev, src, short,
                   f"{nom} {rn:.2f}, {mn:.3g} N·m against {prop} {rp:.2f}, {mp:.3g} N·m")


def mission_claims(report) -> list[Verdict]:
    """Claims of chapter 3 (``pipe``, ``ring``) or chapter 4 (``tray``) for a MissionReport."""
    name = report.mission.name
    prop = report.thesis_proposed
    if name == "pipe":
        src = "ch. 3, scenario 1 (pipe)"
        return [
            _stays_inside(report, prop, (0, 1, 2), "position", src),
            _smc_breaks(report, (0, 1, 2), "SMC violates all three position bounds "
                        "(at t ≈ 24 s and 51 s)", src),
            _smc_attitude(report, prop, src),
            _rms_lower(report, prop, src),
            _drop_claim(report, prop, "B1", src),
            _passes(report, prop, "pipes", src),
            _footnote(report, prop, "ch. 4, footnote on standard BLF controllers (tested on the "
                      "pipe)"),
        ]
    if name == "ring":
        src = "ch. 3, scenario 2 (ring)"
        plans = {p.payload.name: p for p in report.mission.payloads}
        b1, b2 = plans.get("B1"), plans.get("B2")
        out = [_stays_inside(report, prop, tuple(range(6)), "position and attitude", src)]
        if b1 is not None:
            out.append(_smc_breaks(report, (2,), "SMC breaks the z bound while carrying B1", src,
                                   window=(b1.pick_time, b1.drop_time or np.inf)))
        if b2 is not None:
            out.append(_smc_breaks(report, (1, 2), "SMC breaks the y and z bounds while "
                                   "carrying B2 (88-115 s)", src,
                                   window=(b2.pick_time, b2.drop_time or np.inf)))
        out += [_smc_attitude(report, prop, src), _rms_lower(report, prop, src),
                _drop_claim(report, prop, "B1", src), _passes(report, prop, "rings", src),
                _footnote(report, prop, "ch. 4, footnote on standard BLF controllers (tested on "
                          "the ring)")]
        return out
    if name == "tray":
        src = "ch. 4, experiment"
        out = [_stays_inside(report, prop, tuple(range(6)), "position and attitude", src)]
        rates = _rates_inside(report, prop, src)
        if rates is not None:
            out.append(rates)
        out += [
            _smc_breaks(report, (0, 1, 2, 3, 4), "SMC breaches the x, y, z, φ and θ bounds",
                        src),
            _rms_lower(report, prop, src),
            _drop_claim(report, prop, report.mission.payloads[0].payload.name, src,
                        where="inside the moving tray") if report.mission.payloads else
            Verdict("the payload lands in the tray", UNTESTED, "no payload", src,
                    "the payload in the tray"),
            _altitude_at_release(report, prop, src),
            _footnote(report, prop, "ch. 4, footnote on standard BLF controllers"),
        ]
        return out
    return [_stays_inside(report, prop, tuple(range(6)), "position and attitude", name),
            _rms_lower(report, prop, name)]
