"""The thesis's claims, one line each, with a verdict computed from our run.

Each study of the thesis (chapter 2: manipulator, symmetric and asymmetric bounds; chapter 3:
pipe and ring scenarios; chapter 4: the tray experiment) makes a few qualitative claims in its
text.  :func:`manipulator_claims` and :func:`mission_claims` state them and decide each from
the numbers of *our* run, with the number that decides it.  Verdicts are ``holds``, ``does not hold``, ``partly`` or ``not tested``
(the run does not contain what the claim is about: a controller left out with
``--controllers``, or a horizon shortened by ``--quick`` that ends before the event).

The thesis's numbers come from Gazebo/RotorS and a real vehicle, ours from this project's
simulator; a verdict says what our run shows, nothing about the thesis's experiment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HOLDS = "holds"
FAILS = "does not hold"
PARTLY = "partly"
UNTESTED = "not tested"

AXES = ("x", "y", "z", "phi", "theta", "psi")


@dataclass(frozen=True)
class Verdict:
    """One thesis claim and what our run says about it.

    Attributes
    ----------
    claim : str
        The thesis's claim in one line.
    status : str
        :data:`HOLDS`, :data:`FAILS`, :data:`PARTLY` or :data:`UNTESTED`.
    evidence : str
        The number(s) that decide it, in plain words.
    source : str
        Where the thesis says it (chapter / section).
    """

    claim: str
    status: str
    evidence: str
    source: str = ""

    def line(self) -> str:
        """``[holds] claim — evidence`` for the terminal."""
        return f"[{self.status}] {self.claim}: {self.evidence}"

    def as_dict(self) -> dict:
        return dict(claim=self.claim, status=self.status, evidence=self.evidence,
                    source=self.source)


def _grade(n_ok: int, n: int) -> str:
    return HOLDS if n_ok == n else FAILS if n_ok == 0 else PARTLY


# --- chapter 2: manipulator ------------------------------------------------------------------
def _worst(run) -> tuple[float, str]:
    m = max(run.metrics, key=lambda m: m.peak_ratio)
    return float(m.peak_ratio), m.name


def _manip_run(study, prefix):
    return next((r for r in study.runs if r.label.startswith(prefix)), None)


def manipulator_claims(study, gains=None) -> list[Verdict]:
    """Claims of chapter 2 for a :class:`~blfquad.scenarios.manipulator.StudyResult`.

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
    if blf is None:
        out.append(Verdict(f"the BLF keeps both joint errors inside the {kind} bounds", UNTESTED,
                           "no BLF run", src))
    else:
        ratio, joint = _worst(blf)
        done = blf.result.outcome.kind.value == "completed"
        ok = blf.stayed_inside
        out.append(Verdict(
            f"the BLF keeps both joint errors inside the {kind} bounds", HOLDS if ok else FAILS,
            f"largest |e|/bound = {ratio:.3f} ({joint}) over {blf.metrics[0].duration:g} s"
            + ("" if done else f"; {blf.result.outcome}"), src))
    if pid is None:
        out.append(Verdict("the similarly tuned PID violates the bounds", UNTESTED, "no PID run",
                           src))
    else:
        ratio, joint = _worst(pid)
        out.append(Verdict(
            "the similarly tuned PID violates the bounds",
            HOLDS if not pid.stayed_inside else FAILS,
            f"PID largest |e|/bound = {ratio:.3f} ({joint}); >= 1 means a violation", src))
    if gains is not None:
        blfs = [r for r in gains.runs if r.label.startswith("BLF")]
        inside = [r for r in blfs if r.stayed_inside]
        worst = max((_worst(r)[0] for r in blfs), default=float("nan"))
        out.append(Verdict(
            "with every (K1, K2) pair of the gain study the errors obey the bounds regardless",
            _grade(len(inside), len(blfs)) if blfs else UNTESTED,
            f"{len(inside)} of {len(blfs)} gain pairs stay inside; largest |e|/bound = {worst:.3f}",
            "ch. 2, gain study"))
    return out


# --- chapters 3 and 4: missions --------------------------------------------------------------
def _flight(report, name):
    return next((f for f in report.flights if f.controller == name), None)


def _ratios(flight) -> np.ndarray:
    """Largest |e|/bound per component (six), from the engine's counters."""
    return np.asarray([m.peak_ratio for m in flight.metrics], float)


def _flown(flight) -> float:
    return float(flight.result.t[-1]) if flight.result.n else 0.0


def _window_ratio(flight, bounds, comps, t0, t1) -> tuple[float, int]:
    """Largest |e|/bound of components ``comps`` recorded in ``[t0, t1]`` and the worst one."""
    res = flight.result
    sel = (res.t >= t0) & (res.t <= t1)
    if not np.any(sel):
        return float("nan"), -1
    lo, hi = (np.asarray(b, float) for b in bounds)
    e = res.e[sel][:, list(comps)]
    r = np.where(e >= 0, e / hi[list(comps)], e / lo[list(comps)])
    worst = np.nanmax(r, axis=0)
    k = int(np.nanargmax(worst))
    return float(worst[k]), int(comps[k])


def _missing(names) -> str:
    return "not run: " + ", ".join(names)


def _stays_inside(report, proposed, comps, what, src) -> Verdict:
    f = _flight(report, proposed)
    claim = f"the proposed controller ({proposed}) keeps the {what} errors inside their bounds"
    if f is None:
        return Verdict(claim, UNTESTED, _missing([proposed]), src)
    r = _ratios(f)[list(comps)]
    k = int(np.argmax(r))
    full = _flown(f) >= report.mission.spec.duration - 1e-6
    ok = bool(r[k] < 1.0) and full
    ev = (f"largest |e|/bound = {r[k]:.3f} ({AXES[comps[k]]}); flew {_flown(f):.2f} of "
          f"{report.mission.spec.duration:g} s")
    if not full:
        ev += f" ({f.result.outcome})"
    return Verdict(claim, HOLDS if ok else FAILS, ev, src)


def _smc_breaks(report, comps, claim, src, window=None) -> Verdict:
    f = _flight(report, "smc")
    if f is None:
        return Verdict(claim, UNTESTED, _missing(["smc"]), src)
    if window is not None:
        t0, t1 = window
        if _flown(f) < t0:
            return Verdict(claim, UNTESTED, f"the run ends at {_flown(f):.1f} s, before "
                           f"{t0:g} s", src)
        parts = [(AXES[i], _window_ratio(f, report.mission.bounds, [i], t0, t1)[0])
                 for i in comps]
        where = f" in {t0:g}-{min(t1, _flown(f)):g} s"
    else:
        parts = [(AXES[i], _ratios(f)[i]) for i in comps]
        where = ""
    broken = [a for a, r in parts if r >= 1.0]
    ev = "SMC |e|/bound" + where + ": " + ", ".join(f"{a} {r:.2f}" for a, r in parts)
    return Verdict(claim, _grade(len(broken), len(parts)), ev, src)


def _smc_attitude(report, proposed, src) -> Verdict:
    claim = ("SMC stays inside the attitude bounds but with larger attitude errors than the "
             "proposed controller")
    f, p = _flight(report, "smc"), _flight(report, proposed)
    if f is None or p is None:
        return Verdict(claim, UNTESTED, _missing([n for n, x in (("smc", f), (proposed, p))
                                                  if x is None]), src)
    inside = bool(np.all(_ratios(f)[3:6] < 1.0))
    rs = [m.rms for m in f.metrics[3:6]]
    rp = [m.rms for m in p.metrics[3:6]]
    larger = sum(a > b for a, b in zip(rs, rp))
    n_ok = int(inside) + int(larger == 3)
    ev = (f"SMC attitude |e|/bound max {np.max(_ratios(f)[3:6]):.2f}; RMS SMC vs {proposed} "
          + ", ".join(f"{a} {x:.2f}/{y:.2f} deg" for a, x, y in zip(AXES[3:], rs, rp)))
    return Verdict(claim, _grade(n_ok, 2), ev, src)


def _rms_lower(report, proposed, src) -> Verdict:
    claim = f"the proposed controller ({proposed}) has lower RMS errors than SMC on every axis"
    f, p = _flight(report, "smc"), _flight(report, proposed)
    if f is None or p is None:
        return Verdict(claim, UNTESTED, _missing([n for n, x in (("smc", f), (proposed, p))
                                                  if x is None]), src)
    lower = [a for a, ms, mp in zip(AXES, f.metrics, p.metrics) if mp.rms < ms.rms]
    ev = f"lower on {len(lower)} of 6 axes ({', '.join(lower) or 'none'})"
    full = _flown(p) >= report.mission.spec.duration - 1e-6
    if not full:  # RMS over a flight that stopped early says nothing about the mission
        ev = (f"{proposed} stopped at {_flown(p):.2f} s of {report.mission.spec.duration:g} s "
              f"({p.result.outcome.kind.value}); over that span " + ev)
        return Verdict(claim, FAILS, ev, src)
    return Verdict(claim, _grade(len(lower), 6), ev, src)


def _drop_claim(report, proposed, payload, src, where="on its drop point") -> Verdict:
    claim = f"{payload} lands {where} with the proposed controller but not with SMC"
    plan = next((p for p in report.mission.payloads if p.payload.name == payload), None)
    if plan is None or plan.drop_time is None:
        return Verdict(claim, UNTESTED, f"no release of {payload} in this scenario", src)
    if report.mission.spec.duration < plan.drop_time:
        return Verdict(claim, UNTESTED, f"the horizon ({report.mission.spec.duration:g} s) ends "
                       f"before the release at {plan.drop_time:g} s", src)
    parts, n_ok, n = [], 0, 0
    for name, want in ((proposed, True), ("smc", False)):
        f = _flight(report, name)
        if f is None:
            parts.append(f"{name} not run")
            continue
        n += 1
        d = next((d for d in f.drops if d.target == payload), None)
        if d is None:
            parts.append(f"{name} never released it (flew {_flown(f):.2f} s: "
                         f"{f.result.outcome.kind.value})")
            hit = False
        else:
            hit = bool(d.hit)
            parts.append(f"{name} miss {d.miss_distance:.3f} m ({'on' if hit else 'off'} target)")
        n_ok += int(hit == want)
    return Verdict(claim, _grade(n_ok, n) if n else UNTESTED, "; ".join(parts), src)


def _passes(report, proposed, kinds, src) -> Verdict:
    claim = (f"the vehicle passes through the {kinds} with the proposed controller, not with "
             "SMC")
    parts, n_ok, n = [], 0, 0
    for name, want in ((proposed, True), ("smc", False)):
        f = _flight(report, name)
        if f is None:
            parts.append(f"{name} not run")
            continue
        n += 1
        full = _flown(f) >= report.mission.spec.duration - 1e-6
        clean = not f.hit_obstacles and full
        n_ok += int(clean == want)
        cl = min((v for k, v in f.min_clearance.items() if k != "ground"), default=float("nan"))
        parts.append(f"{name}: min clearance {cl:.3f} m, hit {', '.join(f.hit_obstacles) or 'none'}"
                     + ("" if full else f", stopped at {_flown(f):.2f} s"))
    return Verdict(claim, _grade(n_ok, n) if n else UNTESTED, "; ".join(parts), src)


def _altitude_at_release(report, proposed, src) -> Verdict:
    claim = "SMC climbs sharply at the release while the proposed controller holds altitude"
    name = report.mission.payloads[0].payload.name if report.mission.payloads else ""
    f, p = _flight(report, "smc"), _flight(report, proposed)
    if f is None or p is None:
        return Verdict(claim, UNTESTED, _missing([n for n, x in (("smc", f), (proposed, p))
                                                  if x is None]), src)
    ts, tp = f.drop_transient.get(name), p.drop_transient.get(name)
    if ts is None or tp is None:
        who = [n for n, t in (("smc", ts), (proposed, tp)) if t is None]
        t_rel = report.mission.payloads[0].drop_time
        covered = t_rel is not None and report.mission.spec.duration >= t_rel
        return Verdict(claim, FAILS if covered and proposed in who else UNTESTED,
                       f"{', '.join(who)} did not fly to the release"
                       + (f" at {t_rel:g} s" if t_rel is not None else ""), src)
    zb = float(report.mission.bounds[1][2])
    smc_jump = abs(ts["max_excursion"]) >= zb
    held = abs(tp["max_excursion"]) < zb
    ev = (f"largest altitude error after the release: SMC {ts['max_excursion']:+.3f} m, "
          f"{proposed} {tp['max_excursion']:+.3f} m (z bound {zb:g} m)")
    return Verdict(claim, _grade(int(smc_jump) + int(held), 2), ev, src)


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
                _drop_claim(report, prop, "B1", src), _passes(report, prop, "rings", src)]
        return out
    if name == "tray":
        src = "ch. 4, experiment"
        out = [_stays_inside(report, prop, tuple(range(6)), "position and attitude", src)]
        p = _flight(report, prop)
        if p is not None and p.rate_metrics:
            t_out = max(m["time_outside"] for m in p.rate_metrics)
            full = _flown(p) >= report.mission.spec.duration - 1e-6
            ev = (f"time beyond the rate bounds {t_out:.3f} s over {_flown(p):.2f} s flown"
                  if np.isfinite(t_out) else
                  f"flew {_flown(p):.2f} s ({p.result.outcome}): too short to measure rates")
            out.append(Verdict(f"the proposed controller ({prop}) keeps the velocity and "
                               "attitude-rate errors inside their bounds",
                               HOLDS if t_out == 0 and full else FAILS, ev, src))
        out += [
            _smc_breaks(report, (0, 1, 2, 3, 4), "SMC breaches the x, y, z, φ and θ bounds",
                        src),
            _rms_lower(report, prop, src),
            _drop_claim(report, prop, report.mission.payloads[0].payload.name, src,
                        where="inside the moving tray") if report.mission.payloads else
            Verdict("the payload lands in the tray", UNTESTED, "no payload", src),
            _altitude_at_release(report, prop, src),
        ]
        return out
    return [_stays_inside(report, prop, tuple(range(6)), "position and attitude", name),
            _rms_lower(report, prop, name)]
