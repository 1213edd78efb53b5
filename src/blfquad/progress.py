"""Progress on stderr that reads well in a terminal and in a log.

* :func:`bar`: a tqdm bar on a terminal; elsewhere (a log, a pipe) :class:`LineProgress`, plain
  lines, one per step (no ``\r`` frames), at most one per ``every`` seconds for fast steps.
* :class:`CompileWatch`: what Numba compiles, while it compiles (the first run of an
  installation, ``blfquad reproduce``'s warm-up): one line per compiled function with an
  estimate of the time left.

Numba announces every compile that misses its on-disk cache as a ``numba:compile`` event
(:mod:`numba.core.event`); :class:`CompileWatch` listens to them and records each function's
compile time.  The *top-level* compiles (not a callee compiled inside another's compile) are the
steps the progress counts.

The estimate (:func:`estimate_left`) comes from a profile measured on one machine: the seconds
each top-level compile took there (``compile_profile.json`` beside this file, written by
``bench/cold_reproduce.py profile``).  Before any compile it is that profile's sum scaled by
:func:`machine_factor` (a 0.15 s pure-Python probe timed here and, in each profiled process,
before and after its compile: Numba's compiler is Python code on one core, so the probe slows
down with it under load).  As compiles finish, the scale moves from the probe's to the pace of
the compiles done here (their time over their profile time; :data:`PRIOR_S`), which follows the
load of the last minutes rather than of the first 0.15 s.  docs/compile_time.md has the
measured error.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

PROFILE = Path(__file__).with_name("compile_profile.json")


def is_terminal(stream) -> bool:
    """Whether ``stream`` is an interactive terminal."""
    return bool(getattr(stream, "isatty", lambda: False)())


class LineProgress:
    """tqdm's interface (``update``, ``set_description_str``, ``write``, ``close``) as plain
    lines: ``desc: n/total unit (elapsed s, about T s left)``.

    A line is printed when the description changes, and on ``update`` when at least ``every``
    seconds passed since the last line (0: every update) or the count reached ``total``.
    """

    def __init__(self, total: int, initial: int = 0, unit: str = "step", desc: str = "",
                 file=None, every: float = 0.0, disable: bool = False):
        self.total, self.n, self.unit, self.desc = int(total), int(initial), unit, desc
        self.file = sys.stderr if file is None else file
        self.every, self.disable = float(every), bool(disable)
        self.start = self._last = time.perf_counter()
        self._initial = int(initial)

    def _line(self) -> None:
        if self.disable:
            return
        el = time.perf_counter() - self.start
        done = self.n - self._initial
        left = ""
        if 0 < done and self.n < self.total:
            left = f", about {_duration(el / done * (self.total - self.n))} left"
        head = f"{self.desc}: " if self.desc else ""
        print(f"{head}{self.n}/{self.total} {self.unit}s ({_duration(el)}{left})",
              file=self.file, flush=True)
        self._last = time.perf_counter()

    def update(self, n: int = 1) -> None:
        self.n += int(n)
        if n and (self.n >= self.total or time.perf_counter() - self._last >= self.every):
            self._line()

    def set_description_str(self, desc: str, refresh: bool = True) -> None:
        if desc != self.desc:
            self.desc = desc
            self._line()

    def write(self, text: str, file=None) -> None:
        if not self.disable:
            print(text, file=self.file if file is None else file, flush=True)

    def close(self) -> None:
        pass


def bar(total: int, initial: int = 0, unit: str = "step", desc: str = "", file=None,
        disable: bool = False, every: float = 0.0, **tqdm_options):
    """A tqdm bar on ``file`` (default stderr) when it is a terminal, else a
    :class:`LineProgress` (``every``: its least seconds between two lines)."""
    file = sys.stderr if file is None else file
    if is_terminal(file):
        from tqdm import tqdm

        return tqdm(total=total, initial=initial, unit=unit, desc=desc or None, file=file,
                    disable=disable, **tqdm_options)
    return LineProgress(total, initial, unit, desc, file, every, disable)


@dataclass
class Compiled:
    """One compile Numba did (a cache miss).

    Attributes
    ----------
    name : str
        ``module.qualname`` of the Python function, without the ``blfquad.`` prefix.
    seconds : float
        Wall time of its compile, s, its callees' compiles included.
    depth : int
        0 for a top-level compile, 1 for a callee compiled inside it, ...
    """

    name: str
    seconds: float
    depth: int


def function_name(dispatcher) -> str:
    """``controllers.robust.robust_step`` for a dispatcher of ``blfquad.controllers.robust``."""
    fn = getattr(dispatcher, "py_func", None)
    mod = getattr(fn, "__module__", "") or ""
    name = f"{mod}.{getattr(fn, '__qualname__', repr(dispatcher))}"
    return name.removeprefix("blfquad.")


def probe_seconds(repeat: int = 6) -> float:
    """Seconds of a fixed piece of pure-Python work (dicts, tuples, small objects, as Numba's
    typing does), the mean of ``repeat`` (about 0.025 s each on a free core of this machine).
    The mean, not the best: on a loaded machine the process gets part of a core, and the probe
    should see that share as the compile will."""
    total = 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        acc: dict = {}
        for i in range(60_000):
            key = ("v", i % 97)
            acc[key] = acc.get(key, 0) + len(str(i))
            _ = [key, i, acc].__len__()
        total += time.perf_counter() - t0
    return total / repeat


def load_profile(path: Path = PROFILE) -> dict:
    """The measured profile: ``{"probe_s": float, "kinds": {kind: [[name, seconds], ...]}}``
    (an empty profile when the file is missing)."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {"probe_s": 0.0, "kinds": {}}


def machine_factor(profile: dict, probe: float | None = None) -> float:
    """How many times slower than the profile's machine this one is now (>= 0.25); 1.0 when
    the profile has no probe time."""
    ref = float(profile.get("probe_s") or 0.0)
    if ref <= 0.0:
        return 1.0
    return max(0.25, (probe_seconds() if probe is None else probe) / ref)


def planned(profile: dict, kinds) -> list[tuple[str, float]]:
    """The top-level compiles the profile lists for ``kinds`` (in order, each name once)."""
    seen, out = set(), []
    for kind in kinds:
        for name, secs in profile.get("kinds", {}).get(kind, []):
            if name not in seen:
                seen.add(name)
                out.append((name, float(secs)))
    return out


#: Profile seconds of compiles the probe's ``factor`` counts as (its weight against the pace
#: of the compiles done here): one function's compile time moves with the load by a factor of
#: up to 4 between two cold runs (pid_step 5.2 s in the profile, 1.3 s in the next run), so the
#: pace replaces the probe only gradually.  In the cold reproduce of docs/compile_time.md the
#: time left was 0.8-2.5 times the real one without this weight, 0.8-1.6 times with it.
PRIOR_S = 30.0


def estimate_left(plan: list[tuple[str, float]], done: list[Compiled], factor: float,
                  prior: float = PRIOR_S, elsewhere=()) -> float:
    """Seconds left: the profile time of the planned compiles not yet done (here, or in the
    second process: the names ``elsewhere``), times a scale between ``factor``
    (:func:`machine_factor`) and the ratio of the time the done ones took here to their profile
    time, ``(here + factor * prior) / (profile + prior)``."""
    ref = dict(plan)
    top = [c for c in done if c.depth == 0]
    names = {c.name for c in top} | set(elsewhere)
    done_ref = sum(ref.get(c.name, 0.0) for c in top)
    done_here = sum(c.seconds for c in top if c.name in ref)
    scale = ((done_here + factor * prior) / (done_ref + prior) if done_ref + prior > 0
             else factor)
    return scale * sum(s for n, s in plan if n not in names)


def _duration(seconds: float) -> str:
    s = max(0, int(round(seconds)))
    return f"{s // 60} min {s % 60:02d} s" if s >= 60 else f"{s} s"


class FlightLine:
    """A ``callback(done_s, total_s, wall_s)`` for :class:`blfquad.sim.simulate.watch_flights`
    that shows ``flying: 12.0 of 60.0 s simulated (20 %), about 31 s left`` on ``file`` once
    an engine call has taken ``after`` seconds of wall time (short flights say nothing).

    On a terminal the line is rewritten in place (and cleared at the end); in a log one plain
    line every ``every`` seconds.  The time left is the call's wall time so far scaled by the
    share still to fly.
    """

    def __init__(self, file=None, after: float = 3.0, every: float = 10.0, what: str = "flying"):
        self.file = sys.stderr if file is None else file
        self.after, self.every, self.what = float(after), float(every), what
        self._tty = is_terminal(self.file)
        self._last = -float("inf")
        self._shown = False
        self.lines = 0  # lines written (a log's) or frames drawn (a terminal's)

    def __call__(self, done: float, total: float, wall: float) -> None:
        if total <= 0 or wall < self.after:
            return
        if done >= total:  # the call ended
            if self._tty and self._shown:
                print("\r" + " " * (_columns(self.file) - 1) + "\r", end="", file=self.file,
                      flush=True)
            self._shown, self._last = False, -float("inf")
            return
        now = time.perf_counter()
        if not self._tty and now - self._last < self.every:
            return
        left = f", about {_duration(wall / done * (total - done))} left" if done > 0 else ""
        status(f"{self.what}: {done:.1f} of {total:.1f} s simulated ({done / total:.0%}){left}",
               self.file, self._tty)
        self._last, self._shown = now, True
        self.lines += 1


class CompileWatch:
    """Listens to Numba's compiles while active (a context manager) and reports them.

    Parameters
    ----------
    plan : list of (str, float)
        The expected top-level compiles and their profile seconds (:func:`planned`); may be
        empty (then no step count and no estimate are shown).
    factor : float
        :func:`machine_factor`, the estimate's scale before the first compile ends.
    file : text stream or None
        Where to write the progress (None: record only).  On a terminal one line is rewritten
        in place; otherwise one plain line per compile (no ``\\r`` in logs).
    beside : callable, optional
        ``beside() -> (names, running)``: the functions a second process has compiled so far
        and whether it still runs (:func:`blfquad.sim.engine.compiled_beside`); they count as
        done.
    share : int
        Processes expected to share the compiles (2 where a core is idle for the second
        one): the time left is divided by it until the second process has run and left.
    """

    def __init__(self, plan=(), factor: float = 1.0, file=None, beside=None, share: int = 1):
        self.plan = list(plan)
        self.factor = factor
        self.file = file
        self.beside = beside
        self.share = max(1, int(share))
        self.elsewhere: set[str] = set()  # compiled by the second process
        self._ran = False  # the second process has been seen running
        self.done: list[Compiled] = []
        self._stack: list[tuple[str, float]] = []
        self._tty = is_terminal(file)
        self._listener: object = None
        self.started = time.perf_counter()

    # -- numba's listener interface (numba.core.event.Listener) --
    def on_start(self, event) -> None:
        name = function_name(event.data["dispatcher"])
        if not self._stack:
            self._show(name)
        self._stack.append((name, time.perf_counter()))

    def on_end(self, event) -> None:
        if not self._stack:  # pragma: no cover - an end without its start
            return
        name, t0 = self._stack.pop()
        self.done.append(Compiled(name, time.perf_counter() - t0, len(self._stack)))

    def __enter__(self):
        from numba.core import event as ev

        watch = self

        class _Listener(ev.Listener):
            def on_start(self, event):
                watch.on_start(event)

            def on_end(self, event):
                watch.on_end(event)

        self._listener = _Listener()
        ev.register("numba:compile", self._listener)
        self.started = time.perf_counter()
        return self

    def __exit__(self, *exc) -> None:
        from numba.core import event as ev

        ev.unregister("numba:compile", self._listener)
        if self._tty and self.file is not None:
            print(file=self.file, flush=True)  # end the line rewritten in place

    # -- reporting --
    @property
    def top(self) -> list[Compiled]:
        """The finished top-level compiles."""
        return [c for c in self.done if c.depth == 0]

    def _show(self, name: str) -> None:
        if self.file is None:
            return
        running = False
        if self.beside is not None:
            names, running = self.beside()
            self.elsewhere |= names
            self._ran |= running
        done = {c.name for c in self.top} | self.elsewhere
        if self.plan:  # the planned ones done (a helper compiled apart is not one of them)
            n = min(len(done & {name for name, _ in self.plan}) + 1, len(self.plan))
            count = f"{n}/{len(self.plan)}"
            secs = estimate_left(self.plan, self.done, self.factor, elsewhere=self.elsewhere)
            secs /= self.share if running or not self._ran else 1
            left = f", about {_duration(secs)} left"
        else:
            count, left = f"{len(done) + 1}", ""
        status(f"compiling {count}: {name}{left}", self.file, self._tty)

    def table(self) -> list[tuple[str, float, int]]:
        """(name, seconds, callees compiled inside) of each top-level compile, in order."""
        out, inner = [], 0
        for c in self.done:
            if c.depth == 0:
                out.append((c.name, c.seconds, inner))
                inner = 0
            else:
                inner += c.depth == 1
        return out


def status(text: str, file, tty: bool) -> None:
    """Show ``text`` as a status line: rewritten in place, cut to the width, on a terminal; a
    plain line otherwise (a log keeps every line)."""
    if tty:
        width = _columns(file)
        print("\r" + text[: width - 1].ljust(width - 1), end="", file=file, flush=True)
    else:
        print(text, file=file, flush=True)


def _columns(stream) -> int:
    import shutil

    return max(20, shutil.get_terminal_size((80, 24)).columns) if stream is sys.stderr or \
        stream is sys.stdout else 80
