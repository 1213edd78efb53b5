"""Count the hostile inputs of issue #27 (items 2-8) that end clearly.

Each case runs in its own subprocess (a hang is a timeout, not a stuck bench).  A command-line
case is *clear* when it exits with its documented code (2 for bad input, 130 for Ctrl-C) with
exactly one line on stderr, no traceback, and its post-condition holds (nothing written
through a planted link, nothing written into the current folder).  A Python-API case is clear
when it raises one ``ValueError`` or ``TypeError`` whose message names the argument (or ends in
the documented terminal outcome), with nothing else on stderr.

Usage::

    PYTHONPATH=src python bench/hostile_inputs.py            # this checkout
    PYTHONPATH=/work/main/src python bench/hostile_inputs.py  # another one

Prints one line per case (CLEAR or NOT and why) and the count.  Slow cases (a flight that
should have been refused) are cut at ``TIMEOUT`` seconds and count as not clear.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

TIMEOUT = float(os.environ.get("HOSTILE_TIMEOUT", "90"))
PY = sys.executable

#: Python-API cases: (label, names the message must contain, code).  The code runs after
#: ``import numpy as np``; it may call ``outcome(text)`` to report a documented terminal
#: outcome (counted clear), an ``OutsideBoundsWarning`` is one (a BLF law says it is undefined
#: there), and it must otherwise raise.
API = [
    ("QuadrotorPlant(5)", ["vehicle"],
     "from blfquad.models.quadrotor import QuadrotorPlant; QuadrotorPlant(5)"),
    ("QuadrotorPlant(None)", ["vehicle"],
     "from blfquad.models.quadrotor import QuadrotorPlant; QuadrotorPlant(None)"),
    ("simulate(duration=1e9)", ["duration"], """
from blfquad import simulate
from blfquad.controllers.geometric import GeometricController
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.quadrotor import HoverReference
p = QuadrotorPlant("pelican")
simulate(p, GeometricController(), HoverReference((0, 0, 1)), p.hover_state((0, 0, 1)), 1e9)
"""),
    ("simulate(physics_rate=10**12)", ["physics"], """
from blfquad import simulate
from blfquad.controllers.geometric import GeometricController
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.quadrotor import HoverReference
p = QuadrotorPlant("pelican")
simulate(p, GeometricController(), HoverReference((0, 0, 1)), p.hover_state((0, 0, 1)), 1.0,
         physics_rate=10**12, control_rate=500)
"""),
    ('simulate(duration="10")', ["duration"], """
from blfquad import simulate
from blfquad.controllers.geometric import GeometricController
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.quadrotor import HoverReference
p = QuadrotorPlant("pelican")
simulate(p, GeometricController(), HoverReference((0, 0, 1)), p.hover_state((0, 0, 1)), "10")
"""),
    ("simulate: zero quaternion in x0", ["quaternion"], """
from blfquad import simulate
from blfquad.controllers.geometric import GeometricController
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.quadrotor import HoverReference
p = QuadrotorPlant("pelican")
x0 = p.hover_state((0, 0, 1)); x0[6:10] = 0.0
simulate(p, GeometricController(), HoverReference((0, 0, 1)), x0, 0.1)
"""),
    ("Event action returning None", ["event"], """
from blfquad import simulate
from blfquad.sim.simulate import Event
from blfquad.controllers.geometric import GeometricController
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.quadrotor import HoverReference
p = QuadrotorPlant("pelican")
simulate(p, GeometricController(), HoverReference((0, 0, 1)), p.hover_state((0, 0, 1)), 0.1,
         events=[Event(0.05, lambda plant: None, "nothing")])
"""),
    ("RSBController(position_bound=(0.3,))", ["position_bound"],
     "from blfquad.controllers.robust import RSBController; "
     "RSBController(position_bound=(0.3,))"),
    ("RSB update 5 m outside a 0.3 m bound", ["bound"], """
import warnings
from blfquad.controllers.robust import RSBController
from blfquad.references.quadrotor import HoverReference
c = RSBController(); y = np.zeros(13); y[6] = 1.0; y[0] = 5.0
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    c.update(0.0, y, HoverReference((0, 0, 0)).evaluate(0.0))
said = [str(x.message) for x in w if "bound" in str(x.message)]
if said: outcome("warned: " + said[0][:120])
"""),
    ("RSB update y[0] = 1e300", ["measurement"], """
from blfquad.controllers.robust import RSBController
from blfquad.references.quadrotor import HoverReference
c = RSBController(position_bound=(1e301,) * 3); y = np.zeros(13); y[6] = 1.0; y[0] = 1e300
c.update(0.0, y, HoverReference((0, 0, 0)).evaluate(0.0))
"""),
    ("SMC update y[0] = 1e300", ["measurement"], """
from blfquad.controllers.robust import SMCController
from blfquad.references.quadrotor import HoverReference
c = SMCController(); y = np.zeros(13); y[6] = 1.0; y[0] = 1e300
c.update(0.0, y, HoverReference((0, 0, 0)).evaluate(0.0))
"""),
    ("Geometric update y[0] = 1e300", ["measurement"], """
from blfquad.controllers.geometric import GeometricController
from blfquad.references.quadrotor import HoverReference
c = GeometricController(); y = np.zeros(13); y[6] = 1.0; y[0] = 1e300
c.update(0.0, y, HoverReference((0, 0, 0)).evaluate(0.0))
"""),
    ("boolean measurement to RSB", ["measurement"], """
from blfquad.controllers.robust import RSBController
from blfquad.references.quadrotor import HoverReference
y = np.zeros(13, bool); y[6] = True
RSBController().update(0.0, y, HoverReference((0, 0, 0)).evaluate(0.0))
"""),
    ("complex measurement to SymmetricBLF", ["measurement"], """
from blfquad.controllers.blf import SymmetricBLF
SymmetricBLF(0.1).update(0.0, np.zeros(4, complex), np.zeros(6))
"""),
    ("object measurement to AsymmetricBLF", ["measurement"], """
from blfquad.controllers.blf import AsymmetricBLF
AsymmetricBLF(0.1, 0.2).update(0.0, np.array([None] * 4), np.zeros(6))
"""),
    ("env duration=inf", ["duration"],
     "from blfquad.envs import MissionEnv; MissionEnv('pipe', duration=float('inf'))"),
    ("env start_spread=inf", ["start_spread"],
     "from blfquad.envs import MissionEnv; MissionEnv('pipe', start_spread=float('inf'))"),
    ("make_vector_env(num_envs=0)", ["num_envs"],
     "from blfquad.envs import make_vector_env; make_vector_env('pipe', num_envs=0)"),
    ("env.step(action of shape (3,))", ["action"], """
from blfquad.envs import MissionEnv
e = MissionEnv('pipe', duration=0.1); e.reset(seed=0); e.step(np.zeros(3))
"""),
    ("env.step(None)", ["action"], """
from blfquad.envs import MissionEnv
e = MissionEnv('pipe', duration=0.1); e.reset(seed=0); e.step(None)
"""),
    ("env.step(np.zeros((2, 2)))", ["action"], """
from blfquad.envs import MissionEnv
e = MissionEnv('pipe', duration=0.1); e.reset(seed=0); e.step(np.zeros((2, 2)))
"""),
    ("env.step(complex action)", ["action"], """
from blfquad.envs import MissionEnv
e = MissionEnv('pipe', duration=0.1); e.reset(seed=0); e.step(np.zeros(4, complex))
"""),
    ("env.reset(x0 = NaN)", ["x0"], """
from blfquad.envs import MissionEnv
e = MissionEnv('pipe', duration=0.1); e.reset(seed=0, options={"x0": np.full(17, np.nan)})
o, r, term, trunc, info = e.step(e.action_space.sample())
if term: outcome(info["outcome"])
"""),
    ("env.reset(x0[0] = 1e300)", ["x0"], """
from blfquad.envs import MissionEnv
e = MissionEnv('pipe', duration=0.1); x0 = e.mission.x0(); x0[0] = 1e300
e.reset(seed=0, options={"x0": x0})
o, r, term, trunc, info = e.step(e.action_space.sample())
if term: outcome(info["outcome"])
"""),
]

_API_HARNESS = """
import sys, warnings, numpy as np
class _Outcome(Exception):
    pass
def outcome(text):
    raise _Outcome(text)
NAMES = {names!r}
_said = warnings.catch_warnings(record=True)
_caught = _said.__enter__()
warnings.simplefilter("always")
try:
{code}
    _bound = [str(w.message) for w in _caught if w.category.__name__ == "OutsideBoundsWarning"]
    if _bound:  # the documented outcome: a BLF law says it is undefined there
        outcome("warned: " + _bound[0][:120])
except _Outcome as e:
    print("CLEAR outcome:", e)
except (ValueError, TypeError) as e:
    msg = str(e)
    named = all(n.lower() in msg.lower() for n in NAMES)
    one = "\\n" not in msg.strip()
    print(("CLEAR " if named and one else "NOT (message) ") + type(e).__name__ + ": "
          + msg.strip().splitlines()[0][:160])
except BaseException as e:
    print("NOT (raw) " + type(e).__name__ + ": " + str(e).strip()[:160])
else:
    print("NOT (accepted)")
"""


def _blfquad(*args: str) -> list[str]:
    return [PY, "-m", "blfquad", *args]


def cli_cases(tmp: Path) -> list[tuple[str, list[str], int, Path, object]]:
    """(label, argv, expected rc, cwd, post-condition -> str | None) per command-line case."""
    cases = []

    def case(label, argv, rc=2, cwd=None, post=None):
        d = tmp / f"c{len(cases):02d}"
        d.mkdir()
        cases.append((label, argv(d) if callable(argv) else argv, rc, d, post))

    def planted_map(d):
        (d / "R").mkdir()
        (d / "OUTSIDE").mkdir()
        (d / "R" / "map").symlink_to(d / "OUTSIDE")
        return _blfquad("reproduce", "--quick", "--only", "pipe", "--map", "--no-progress",
                        "--out", str(d / "R"))

    def outside_empty(d):
        n = len(list((d / "OUTSIDE").rglob("*")))
        return f"{n} files written through the link" if n else None

    case("reproduce --map --out R with a planted R/map link", planted_map, post=outside_empty)

    def planted_report(d):
        (d / "R").mkdir()
        (d / "elsewhere.html").write_text("keep")
        (d / "R" / "report.html").symlink_to(d / "elsewhere.html")
        return _blfquad("reproduce", "--quick", "--only", "manipulator-sym", "--no-progress",
                        "--out", str(d / "R"))

    def link_kept(d):
        link = d / "R" / "report.html"
        ok = link.is_symlink() and (d / "elsewhere.html").read_text() == "keep"
        return None if ok else "the planted report.html link was replaced or written through"

    case("reproduce --out R with a planted R/report.html link", planted_report, post=link_kept)
    case("feasibility --rate 1e6", _blfquad("feasibility", "pipe", "--controllers", "rsb",
                                            "--rate", "1e6"))
    case("feasibility --rate 1e-9", _blfquad("feasibility", "pipe", "--controllers", "rsb",
                                             "--rate", "1e-9"))
    case("feasibility --controllers mpc", _blfquad("feasibility", "pipe", "--controllers", "mpc"))
    case("feasibility --controllers cbf", _blfquad("feasibility", "pipe", "--controllers", "cbf"))
    case("feasibility --json EXISTING_DIR",
         lambda d: _blfquad("feasibility", "pipe", "--controllers", "rsb", "--json", str(d)))
    ro = "/sys/blfquad.json"
    case("feasibility --json on a read-only filesystem",
         _blfquad("feasibility", "pipe", "--controllers", "rsb", "--json", ro))

    def nothing_in_cwd(d):
        names = [p.name for p in d.iterdir()]
        return f"{len(names)} entries written into the current folder" if names else None

    case('reproduce --map --out ""',
         _blfquad("reproduce", "--quick", "--only", "pipe", "--map", "--no-progress", "--out",
                  ""), post=nothing_in_cwd)
    case('feasibility --json ""', _blfquad("feasibility", "pipe", "--controllers", "rsb",
                                           "--json", ""))

    def scenario(d, text):
        from importlib import resources

        base = resources.files("blfquad.scenarios.data").joinpath("pipe.toml").read_text()
        (d / "m.toml").write_text(base + "\n" + text)
        return _blfquad("run", str(d / "m.toml"), "--controllers", "rsb", "--duration", "1",
                        "--out", str(d / "o"))

    case("[bounds.schedule] times = [-1.0]", lambda d: scenario(
        d, '[bounds.schedule]\nkind = "segments"\nlevels = [1.0, 0.5]\ntimes = [-1.0]\n'
        'transition = 0.5\n'))
    case('[[faults]] index = "0"', lambda d: scenario(
        d, '[[faults]]\nkind = "rotor"\ntime = 1.0\nindex = "0"\nefficiency = 0.5\n'))
    case("--set gains.rsb.position_bound=[0.3]",
         lambda d: _blfquad("run", "pipe", "--controllers", "rsb", "--set",
                            "gains.rsb.position_bound=[0.3]", "--duration", "1", "--out",
                            str(d / "o")))

    def under_file(d):
        (d / "f").write_text("x")
        return _blfquad("reproduce", "--quick", "--only", "manipulator-sym", "--no-progress",
                        "--out", str(d / "f" / "R"))

    case("reproduce --out under a file", under_file)
    case("reproduce --out under a read-only system folder",
         _blfquad("reproduce", "--quick", "--only", "manipulator-sym", "--no-progress", "--out",
                  "/sys/blfquad-R"))

    def dangling(d):
        (d / "R").symlink_to(d / "nowhere")
        return _blfquad("reproduce", "--quick", "--only", "manipulator-sym", "--no-progress",
                        "--out", str(d / "R"))

    case("reproduce --out a dangling symlink", dangling)
    case("sweep --duration 1e-9", lambda d: _blfquad("sweep", "pipe", "--runs", "1",
                                                     "--duration", "1e-9", "--out",
                                                     str(d / "o")))
    return cases


def _one_line(stderr: str) -> str | None:
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    if "Traceback" in stderr or "Exception ignored" in stderr:
        return "traceback on stderr"
    if len(lines) != 1:
        return f"{len(lines)} lines on stderr"
    return None


def run_cli(label, argv, rc, cwd, post) -> tuple[bool, str]:
    try:
        p = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT,
                           start_new_session=True)
    except subprocess.TimeoutExpired:
        return False, f"still running at {TIMEOUT:g} s"
    why = []
    if p.returncode != rc:
        why.append(f"rc {p.returncode} (documented {rc})")
    bad = _one_line(p.stderr)
    if bad:
        why.append(bad)
    extra = post(cwd) if post else None
    if extra:
        why.append(extra)
    last = (p.stderr.strip().splitlines() or [""])[-1][:140]
    return not why, "; ".join(why) or last


def run_api(label, names, code) -> tuple[bool, str]:
    body = _API_HARNESS.format(names=names, code=textwrap.indent(textwrap.dedent(code).strip(),
                                                                 "    "))
    try:
        p = subprocess.run([PY, "-c", body], capture_output=True, text=True, timeout=TIMEOUT,
                           start_new_session=True)
    except subprocess.TimeoutExpired:
        return False, f"still running at {TIMEOUT:g} s"
    out = p.stdout.strip().splitlines()[-1] if p.stdout.strip() else f"rc {p.returncode}"
    noise = [ln for ln in p.stderr.splitlines() if "Exception ignored" in ln or "Traceback" in ln]
    if noise:
        return False, f"{out} (and {len(noise)} exception reports on stderr)"
    return out.startswith("CLEAR"), out


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def sigint_during_summary(tmp: Path, unbuffered: bool = True) -> tuple[bool, str]:
    """SIGINT to a sweep once it prints that its flights ended (unbuffered: at once), so the
    signal lands while it writes the summary: documented one line, rc 130.  (A Ctrl-C after
    the work, as the process exits, is tests/test_results_folder.py's case: it keeps the
    work's exit code.)"""
    out = tmp / f"sigint-{unbuffered}"
    argv = _blfquad("sweep", "pipe", "--runs", "2", "--duration", "0.5", "--out",
                    str(out), "--no-progress")
    env = dict(os.environ, PYTHONUNBUFFERED="1") if unbuffered else None
    # Ctrl-C as at a terminal: a child of a background job inherits SIGINT ignored
    p = subprocess.Popen(argv, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                         start_new_session=True, env=env, preexec_fn=_default_sigint)
    assert p.stdout is not None
    for line in p.stdout:  # "flew N flight(s) ..." is printed when the flights have ended
        if line.startswith(("flew ", "all ")):
            break
    if p.poll() is not None:
        return False, f"ended (rc {p.returncode}) before the summary could be interrupted"
    p.send_signal(signal.SIGINT)
    try:
        _, err = p.communicate(timeout=TIMEOUT)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        return False, "did not end after SIGINT"
    why = []
    want = 130 if unbuffered else 0
    if p.returncode != want:
        why.append(f"rc {p.returncode} (documented {want})")
    bad = _one_line(err) if unbuffered else ("traceback on stderr" if "Traceback" in err
                                             else None)
    if bad:
        why.append(bad)
    return not why, "; ".join(why) or err.strip()[:140] or f"rc {p.returncode}"


def main() -> int:
    import blfquad

    print(f"blfquad from {Path(blfquad.__file__).parent}")
    clear = total = 0
    with tempfile.TemporaryDirectory() as tmp:
        rows = [(lbl, lambda lbl=lbl, a=a, rc=rc, c=c, p=p: run_cli(lbl, a, rc, c, p))
                for lbl, a, rc, c, p in cli_cases(Path(tmp))]
        rows += [(lbl, lambda lbl=lbl, n=n, c=c: run_api(lbl, n, c)) for lbl, n, c in API]
        rows.append(("SIGINT during a sweep's summary", lambda: sigint_during_summary(Path(tmp))))
        only = [w.lower() for w in os.environ.get("HOSTILE_ONLY", "").split("|") if w]
        for label, fn in rows:
            if only and not any(w in label.lower() for w in only):
                continue
            t0 = time.time()
            ok, why = fn()
            total += 1
            clear += ok
            print(f"{'CLEAR' if ok else 'NOT  '} {time.time() - t0:5.1f} s  {label}: {why}",
                  flush=True)
    print(f"{clear} of {total} hostile inputs give one clear line with the documented exit "
          f"code (or a documented outcome)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
