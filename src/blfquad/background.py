"""Work beside the main process on an idle core: the cores this process may use and whether
one is idle (the engine's first compile, :func:`blfquad.sim.engine.compile_in_background`).

Drawing a mission's figures in forked children while the next mission flies was measured and
left out: ``blfquad reproduce`` took 14.0-14.7 s with it against 12.9 s without, the main
process waiting 7.6 s of it for a free child.  A child drew the ring's figures in 1.37 s (1.15 s
after the parent had drawn once) against 0.97 s in a parent that had: each child redoes
matplotlib's warm-up and copies the memory pages it touches.
"""

from __future__ import annotations

import os


def cores() -> int:
    """Cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


#: Set to ``0`` in the environment, nothing runs beside the main process (no engine compiled in
#: a second process).
ENV = "BLFQUAD_BACKGROUND"


def idle_core() -> bool:
    """Whether a core is free for a second process: two or more cores and, where the system
    reports it, a 1-minute load average below ``cores - 0.5`` (this process's own work counts
    about 1 in it; on a busy machine a second process only competes with this one, and starting
    it makes the work slower); always False when the environment sets ``BLFQUAD_BACKGROUND=0``."""
    if os.environ.get(ENV) == "0":
        return False
    n = cores()
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):  # pragma: no cover - no load average (Windows)
        load = 0.0
    return n >= 2 and load < n - 0.5
