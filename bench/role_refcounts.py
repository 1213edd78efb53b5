"""Where a flight's atomic reference counts come from: each engine role given borrowed arrays in
turn (issue #29).

Numba increfs an array argument on entry to a compiled function and decrefs it on exit; its
pruning removes the pair only in simple control flow, and what stays is an atomic add in
``NRT_incref`` / ``NRT_decref`` per array per call.  This bench flies the geometric law's 20 s
circle (``simulate()`` defaults) through the engine, once as packed and once with one role (or
all) replaced by a wrapper that passes that role its arrays ``borrowed``
(:func:`blfquad.sim.scratch.borrowed`, no owner: the count is a null test), the same flight bit
for bit; each variant in a fresh process, CPU ns per physics step (best of ``--rounds``), and,
where ``perf`` runs, the share of the process's samples inside ``NRT_incref`` / ``NRT_decref``.

The engine now calls every role with borrowed arrays (``sim.engine.run_loop``), so on this tree
the variants agree and the share is about 0; run it against a tree before that change to see the
counts it removed::

    python bench/role_refcounts.py --tree /path/to/old/checkout/src

(``--rounds 40`` on the tree before, ae46df7, at load 0.7: as packed 635 ns per step, 16.6 % of
the samples in the atomics; the actuator borrowed 538 ns, 10.2 %; the controller 619 ns, 12.4 %;
the others 629-656 ns, 15.3-16.0 %; every role 537 ns, 5.7 %.  This tree, load 0.9: as packed 424
ns, 2.7 %.  The shares are of the whole process's samples, its start-up included.)

Usage: ``python bench/role_refcounts.py [--tree SRC] [--rounds 20] [--law geometric|rsb]``
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

VARIANTS = ("none", "actuate", "ctrl", "sense", "ref", "post_step", "world", "all")

CHILD = r"""
import sys, time
from numba import njit
from blfquad.controllers.geometric import GeometricController
from blfquad.controllers.robust import RSBController
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.quadrotor import CircleReference
from blfquad.sim import engine as E
from blfquad.sim.scratch import borrowed
from blfquad.sim.simulate import RunSpec, prepare, simulate

variant, rounds, law_name = sys.argv[1], int(sys.argv[2]), sys.argv[3]
plant = QuadrotorPlant("pelican")
ref = CircleReference(center=(0, 0, 1.5), radius=1.0, angular_rate=0.6)
r0 = ref.evaluate(0.0)
x0 = plant.hover_state(r0[:3])
x0[3:6] = r0[3:6]
law = (GeometricController() if law_name == "geometric" else
       RSBController(mass=plant.config.total_mass(), inertia=plant.config.inertia,
                     E_p=0.1, E_q=0.1))
spec = RunSpec(plant=plant, controller=law, reference=ref, x0=x0, duration=20.0)
T, P, S, C, W, B = prepare(spec).args
fn = lambda role: getattr(role, "fn", role)  # a RoleAddress holds its compiled function
ctrl, act, sense, refn, post, world = (fn(C.step), fn(P.actuate), fn(S.sense), fn(C.ref),
                                       fn(P.post_step), fn(W.check))

@njit
def ctrl_b(t, y, r, cp, mem, u, e):
    ctrl(t, borrowed(y), borrowed(r), borrowed(cp), borrowed(mem), borrowed(u), borrowed(e))

@njit
def act_b(u, ap, u_in, sat):
    act(borrowed(u), borrowed(ap), borrowed(u_in), borrowed(sat))

@njit
def sense_b(t, x, sp, nr, y):
    sense(t, borrowed(x), borrowed(sp), borrowed(nr), borrowed(y))

@njit
def ref_b(t, rp, r):
    refn(t, borrowed(rp), borrowed(r))

@njit
def post_b(x, pp):
    post(borrowed(x), borrowed(pp))

@njit
def world_b(t, x, wp, c):
    return world(t, borrowed(x), borrowed(wp), borrowed(c))

ROLES = ["actuate", "ctrl", "sense", "ref", "post_step", "world"]
on = set(ROLES if variant == "all" else [variant])
P = P._replace(actuate=act_b if "actuate" in on else P.actuate,
               post_step=post_b if "post_step" in on else P.post_step)
C = C._replace(step=ctrl_b if "ctrl" in on else C.step, ref=ref_b if "ref" in on else C.ref)
S = S._replace(sense=sense_b if "sense" in on else S.sense)
W = W._replace(check=world_b if "world" in on else W.check)
loop = E.compiled_loop()

def fresh():
    _, P2, _, C2, _, B2 = prepare(spec).args
    return [T, P._replace(x0=P2.x0), S, C._replace(memory=C2.memory.copy()), W, B2]

loop(*fresh())
best = float("inf")
for _ in range(rounds):
    a = fresh()
    t0 = time.process_time()
    loop(*a)
    best = min(best, time.process_time() - t0)
info = a[5].info
assert info[E.INFO_STATUS] == E.COMPLETED, info
from numba.core.runtime.nrt import rtsys
lib = rtsys._library
import hashlib
print("RESULT", best / int(info[E.INFO_STEP]) * 1e9, lib.get_pointer_to_function("NRT_incref"),
      lib.get_pointer_to_function("NRT_decref"),
      hashlib.sha256(a[5].x_end.tobytes() + a[5].x.tobytes()).hexdigest())
"""


def _atomic_share(report: str, inc: int, dec: int) -> float:
    """Percent of samples at addresses inside ``NRT_incref``/``NRT_decref`` (each a few bytes
    long: the 16 bytes from its start)."""
    share = 0.0
    for line in report.splitlines():
        m = re.match(r"\s*([\d.]+)%\s+\[\.\]\s+0x([0-9a-f]+)", line)
        if m and any(0 <= int(m.group(2), 16) - a < 16 for a in (inc, dec)):
            share += float(m.group(1))
    return share


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", help="the src folder of the blfquad to measure (default: this one)")
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--law", choices=("geometric", "rsb"), default="geometric")
    args = ap.parse_args()
    env = dict(os.environ)
    if args.tree:
        env["PYTHONPATH"] = os.pathsep.join(p for p in (args.tree, env.get("PYTHONPATH")) if p)
    perf = shutil.which("perf")
    print(f"{args.law} flight, 20 s circle, each role given borrowed arrays in turn; CPU ns per "
          f"physics step (best of {args.rounds}){'' if perf else ' (perf not found: no shares)'}; "
          f"load {os.getloadavg()[0]:.1f}")
    end_x = None
    with tempfile.TemporaryDirectory() as tmp:
        for v in VARIANTS:
            cmd = [sys.executable, "-c", CHILD, v, str(args.rounds), args.law]
            data = os.path.join(tmp, "perf.data")
            if perf:
                cmd = [perf, "record", "-q", "-o", data, "--"] + cmd
            out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
            ns, inc, dec, x_end = next(line.split()[1:] for line in out.splitlines()
                                       if line.startswith("RESULT"))
            if end_x is not None and x_end != end_x:
                raise SystemExit(f"variant {v} flew another flight (its recording differs)")
            end_x = x_end
            share = ""
            if perf:
                rep = subprocess.run([perf, "report", "-i", data, "--no-children", "--sort",
                                      "symbol", "--stdio"], capture_output=True, text=True).stdout
                pct = _atomic_share(rep, int(inc), int(dec))
                share = f", {pct:.1f} % of samples in NRT_incref/decref"
            print(f"  borrowed: {v:9s} {float(ns):6.0f} ns per step{share}")
    print("  (the same flight in every variant: its end state and recorded states agree bit "
          "for bit)")


if __name__ == "__main__":
    main()
