"""Why the chapter-3 RSB fails on the pipe/ring missions: the tables of docs/chapter3_findings.md.

    PYTHONPATH=src python3 examples/ch3_sensitivity.py table --mass 1.33   # one factor at a time
    PYTHONPATH=src python3 examples/ch3_sensitivity.py grid --scenario pipe # eps_p x mbar
    PYTHONPATH=src python3 examples/ch3_sensitivity.py linear  # hover-linearised G_crit

``table`` and ``grid`` fly the packaged missions with the compiled engine (as ``blfquad run``
does, without figures); ``linear`` linearises one control period of the real law + plant +
allocation + motor lag about hover (central differences) and finds, per motor time constant,
the ε_p where the oscillatory mode turns unstable, and the outer loop's effective velocity gain
there, ``G = (m̄/m)(Λ1p + Λ2p + ρ_p/ε_p)``.

``linear`` needs SciPy (``pip install scipy``; the ``rotorpy`` and ``test`` extras bring it).
"""

from __future__ import annotations

import argparse
import dataclasses
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

from blfquad import RSBController, simulate_many
from blfquad import layout as L
from blfquad.controllers.robust import ROBUST_MEMORY, RobustGains, robust_step
from blfquad.models.quadrotor import (
    QuadrotorPlant,
    load_vehicle,
    quadrotor_deriv,
    quadrotor_post_step,
)
from blfquad.models.rotors import allocate, pack_allocation
from blfquad.studies import build_controller, flight_kwargs, load_mission

AXES = ("x", "y", "z", "phi", "theta", "psi")
_M_INIT, _M_T, _M_F, _M_U = ROBUST_MEMORY.offsets("init", "t", "filter", "filter_in")
assert _M_U == _M_F + 4  # the filter's states and inputs are one slice (HoverLoop)
THESIS = RobustGains.thesis_chapter3()


def fly(scenario, cases, workers=2):
    """``cases``: (label, scenario overrides); returns rows (label, outcome, end, max |e|/k)."""
    runs = []
    for _, ov in cases:
        m = load_mission(scenario, ov)
        runs.append(flight_kwargs(m, build_controller(m, "rsb")))
    rows = []
    for (label, _), res in zip(cases, simulate_many(runs, workers=workers)):
        pr = np.asarray(res.peak_ratio)
        end = res.outcome.time if res.outcome.time is not None else float(res.t[-1])
        rows.append((label, res.outcome.kind.value, end, pr.max(), AXES[int(np.argmax(pr))]))
    return rows


def _vehicle_file(folder, tau_up, tau_down):
    text = (resources.files("blfquad.models") / "vehicles" / "pelican.toml").read_text("utf-8")
    text = text.replace("time_constant_up = 0.0125", f"time_constant_up = {tau_up}")
    text = text.replace("time_constant_down = 0.025", f"time_constant_down = {tau_down}")
    path = Path(folder) / f"pelican_{tau_up}_{tau_down}.toml"
    path.write_text(text, encoding="utf-8")
    return str(path)


def table(args):
    m = args.mass
    with tempfile.TemporaryDirectory() as tmp:
        R = lambda **g: {"gains": {"rsb": {"mass": m, **g}}}  # noqa: E731
        cases = [("corrected law (thesis values)", R()),
                 ("rho_form = lumped", R(rho_form="lumped")),
                 ("attitude_error_half = true", R(attitude_error_half=True)),
                 ("lumped + half", R(rho_form="lumped", attitude_error_half=True)),
                 ("E_p = 0.1", R(E_p=0.1)), ("E_p = 0.9", R(E_p=0.9)),
                 ("eps_p = 0.3", R(eps_p=0.3)), ("eps_p = 1.0", R(eps_p=1.0)),
                 ("lambda2_p = 3", R(lambda2_p=[3, 3, 3])),
                 ("J_bar = true inertia", R(inertia=list(load_vehicle("pelican").inertia))),
                 ("J_bar x 2", R(inertia=[0.04, 0.04, 0.08])),
                 ("filter_frequency = 20", R(filter_frequency=20.0)),
                 ("filter_frequency = 100", R(filter_frequency=100.0)),
                 ("E_q = 0", R(E_q=0.0)), ("eps_q = 0.3", R(eps_q=0.3)),
                 ("no wind", {**R(), "wind": {"mean": [0, 0, 0], "gusts": []}}),
                 ("motors 1 ms", {**R(), "vehicle": _vehicle_file(tmp, 0.001, 0.001)}),
                 ("motors 25 ms up and down", {**R(), "vehicle": _vehicle_file(tmp, 0.025, 0.025)}),
                 ("control 1000 Hz", {**R(), "rates": {"physics": 2000, "control": 1000,
                                                       "record": 50}})]
        rows = fly(args.scenario, cases)
    print(f"{args.scenario}, RSB, mbar = {m} kg\n| change | outcome | ended [s] | max abs(e)/k |")
    print("|---|---|---|---|")
    for label, out, end, ratio, ax in rows:
        print(f"| {label} | {out} | {end:.3f} | {ratio:.3f} ({ax}) |")


def grid(args):
    masses = [1.055, 1.2, 1.33, 1.5, 1.75, 2.0]
    eps = [0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.7, 1.0]
    cases = [((m, e), {"gains": {"rsb": {"mass": m, "eps_p": e}}}) for m in masses for e in eps]
    rows = {lab: r for lab, *r in fly(args.scenario, cases)}
    print(f"{args.scenario}: 'ok' = flew the mission inside every bound, else the time of the "
          f"first violation [s]\n| mbar \\ eps_p | " + " | ".join(map(str, eps)) + " |")
    print("|---" * (len(eps) + 1) + "|")
    for m in masses:
        cells = ["ok" if rows[(m, e)][0] == "completed" else f"{rows[(m, e)][1]:.2f}" for e in eps]
        print(f"| {m} | " + " | ".join(cells) + " |")


# --- hover linearisation of one control period ------------------------------------------------
class HoverLoop:
    """The discrete closed loop about hover: state (plant x, filter states, held filter input)."""

    def __init__(self, ctrl, tau, control_rate=500, physics_rate=1000, z0=1.5):
        cfg = dataclasses.replace(load_vehicle("pelican"), time_constant_up=tau,
                                  time_constant_down=tau)  # symmetric: the map is smooth
        self.plant, self.ctrl, self.cp = QuadrotorPlant(cfg), ctrl, ctrl.params()
        self.pp, self.ap = self.plant.pack(cfg), pack_allocation(cfg)
        self.T, self.n, self.h = 1 / control_rate, physics_rate // control_rate, 1 / physics_rate
        self.r = np.zeros(L.QR_N)
        self.r[2] = z0
        self.m = cfg.total_mass()
        x = self.plant.hover_state((0, 0, z0))
        # the altitude offset where the law's thrust holds the true weight
        k = ctrl.gains.position_bound[2]
        thrust = lambda dz: self._cmd(x + dz * np.eye(17)[2])[0][0] - self.m * cfg.gravity  # noqa
        self.X0 = np.r_[x + brentq(thrust, -0.99 * k, 0.99 * k, xtol=1e-14) * np.eye(17)[2],
                        np.zeros(6)]

    def _cmd(self, x, filt=None):
        """The law's command at ``x`` one control period after the filter state ``filt`` (its
        four states and two held inputs); returns (u, memory after the step)."""
        mem = np.zeros(ROBUST_MEMORY.n)
        if filt is not None:
            mem[_M_INIT], mem[_M_T] = 1.0, 1.0 - self.T
            mem[_M_F:_M_F + 6] = filt  # "filter" (4) then "filter_in" (2), adjacent
        u, e = np.empty(4), np.empty(6)
        robust_step(1.0, np.ascontiguousarray(x[:13]), self.r, self.cp, mem, u, e)
        return u, mem[_M_F:_M_F + 6]

    def step(self, X):
        x = X[:17].copy()
        u, mem = self._cmd(x, X[17:])
        w, sat = np.empty(4), np.zeros(L.SAT_N)
        allocate(u, self.ap, w, sat)
        k = [np.empty(17) for _ in range(4)]
        for _ in range(self.n):  # RK4 with the command held, as the engine does
            quadrotor_deriv(0.0, x, w, self.pp, k[0])
            quadrotor_deriv(0.0, x + 0.5 * self.h * k[0], w, self.pp, k[1])
            quadrotor_deriv(0.0, x + 0.5 * self.h * k[1], w, self.pp, k[2])
            quadrotor_deriv(0.0, x + self.h * k[2], w, self.pp, k[3])
            x = x + self.h / 6 * (k[0] + 2 * k[1] + 2 * k[2] + k[3])
            quadrotor_post_step(x, self.pp)
        return np.r_[x, mem]

    def oscillatory_mode(self):
        """(growth rate 1/s, frequency Hz) of the least damped mode above 1 Hz."""
        X, n = self.X0, self.X0.size
        A = np.empty((n, n))
        for i in range(n):
            d = 1e-6 * max(1.0, abs(X[i]))
            A[:, i] = (self.step(X + d * np.eye(n)[i]) - self.step(X - d * np.eye(n)[i])) / (2 * d)
        lam = np.linalg.eigvals(A)
        s = np.log(lam[np.abs(lam) > 1e-8] + 0j) / self.T
        s = s[np.abs(s.imag) > 2 * np.pi]
        j = int(np.argmax(s.real))
        return s[j].real, abs(s[j].imag) / (2 * np.pi)

    def outer_gain(self):
        """G = (m̄/m)(Λ1p + Λ2p + ρ_p/ε_p) at the equilibrium, 1/s (x axis)."""
        g = self.ctrl.gains
        zp = self.X0[2] - self.r[2]
        nu = -zp / (g.position_bound[2] ** 2 - zp ** 2) - g.lambda2_p[2] * g.lambda1_p[2] * zp
        return g.mass / self.m * (g.lambda1_p[0] + g.lambda2_p[0] + g.rho_p(abs(nu)) / g.eps_p)


def linear(args):
    print("| gains | tau [ms] | eps_p,crit [m/s] | G_crit [1/s] | mode at eps_p = 0.1 |")
    print("|---|---|---|---|---|")
    variants = [{}, {"attitude_error_half": True}, {"rho_form": "lumped"},
                {"lambda2_p": (3.0,) * 3}, {"inertia": tuple(load_vehicle("pelican").inertia)}]
    for extra in variants:
        for tau in (0.001, 0.0125, 0.02, 0.025):
            # the printed values (RobustGains.thesis_chapter3: J̄ = diag(0.02, 0.02, 0.04), the
            # attitude error without ½; RobustGains() are the flying defaults, another J̄ and the
            # ½), m̄ = --mass, then the variant
            gains = {"mass": args.mass, **extra}
            make = lambda e: HoverLoop(RSBController(THESIS, eps_p=e, **gains), tau)  # noqa
            s01, f01 = make(0.1).oscillatory_mode()
            lo, hi = 0.02, 5.0
            while hi / lo > 1.005:  # bisection on the sign of the growth rate
                mid = np.sqrt(lo * hi)
                lo, hi = (mid, hi) if make(mid).oscillatory_mode()[0] > 0 else (lo, mid)
            print(f"| {extra or 'thesis values'} | {tau * 1e3:g} | {hi:.3f} | "
                  f"{make(hi).outer_gain():.1f} | {s01:+.1f}/s at {f01:.1f} Hz |")


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("what", choices=["table", "grid", "linear"])
    p.add_argument("--scenario", default="pipe")
    p.add_argument("--mass", type=float, default=1.33, help="m̄, kg")
    a = p.parse_args()
    {"table": table, "grid": grid, "linear": linear}[a.what](a)
