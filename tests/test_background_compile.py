"""The first flight of a fresh installation compiles the engine in a second process."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from blfquad.sim import engine as E

FLIGHT = """
import sys
import numpy as np
from blfquad.sim import engine as E
if len(sys.argv) > 2:  # the second process whatever the load (its test is the flight's bits)
    E.idle_core = lambda: True
if sys.argv[2:] == ["spawn"]:  # another thread runs: the child is a fresh interpreter
    import threading
    release = threading.Event()
    threading.Thread(target=release.wait, daemon=True).start()
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.controllers.registry import QUADROTOR_CONTROLLERS
from blfquad.references.quadrotor import HoverReference
from blfquad.sim.simulate import RunSpec, prepare, _fly, _finish
children = []  # the child, as compile_in_background left it (prepare may have waited for it)
begin = E.compile_in_background
def watch(*args, **kwargs):
    begin(*args, **kwargs)
    children.append(E._BACKGROUND)
E.compile_in_background = watch
plant = QuadrotorPlant("pelican")
ref = HoverReference((0.0, 0.0, 1.0))
kw = dict(plant=plant, controller=QUADROTOR_CONTROLLERS[sys.argv[1]](), reference=ref,
          x0=plant.hover_state(np.array([0.1, 0.0, 1.0])), duration=0.5)
run = prepare(RunSpec(**kw))
child = children[0] if children else None
print("started" if child is not None else "not started")
(n,) = _fly([run], 1)
E.finish_background()  # it stays for more work until told there is none (or idle)
print("child exit", None if child is None else child.returncode)
print(_finish(run, n).x[-1, 2])
print(type(child).__name__)
"""


def _fly_fresh(cache_dir, law="geometric", *flags, **env) -> list[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), **env)
    out = subprocess.run([sys.executable, "-c", FLIGHT, law, *flags], env=env, check=True,
                         capture_output=True, text=True)
    return out.stdout.split("\n")


def test_a_cached_engine_starts_no_child(monkeypatch):
    monkeypatch.setattr(E, "_BACKGROUND", None)  # (one an earlier test started stays for work)
    monkeypatch.setattr(E, "_CLAIMS", None)
    E.compiled_loop()  # cached in this process
    E.compile_in_background()
    assert E._BACKGROUND is None


def test_a_failed_child_leaves_the_compile_here(monkeypatch, tmp_path):
    failed = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    monkeypatch.setattr(E, "_BACKGROUND", failed)
    monkeypatch.setattr(E, "_CLAIMS", str(tmp_path))
    monkeypatch.setattr(E, "_KERNELS_QUEUED", {"loop"})  # handed the engine, it leaves no mark
    E.compiled_loop.cache_clear()
    loop = E.compiled_loop()  # waits for the child, then compiles or loads here
    assert failed.returncode == 3 and E._BACKGROUND is None
    assert loop.signatures == [E.RUN_LOOP_SIG.args]


@pytest.mark.slow
@pytest.mark.parametrize("law, child", [("geometric", "fork"), ("rsb", "fork"),
                                        ("geometric", "spawn")])  # rsb: its helpers shared too
def test_an_empty_cache_compiles_the_engine_in_a_child_with_the_same_flight(tmp_path, law,
                                                                              child):
    """Fresh cache: the child compiles the engine (exit 0) and the flight is the one flown with
    the compile in this process (``BLFQUAD_BACKGROUND=0``), to the bit; the child is a fork of
    the flight's process, or a fresh interpreter when another thread runs there."""
    background = _fly_fresh(tmp_path / "a", law, child)
    alone = _fly_fresh(tmp_path / "b", law, BLFQUAD_BACKGROUND="0")
    assert (background[0], alone[0]) == ("started", "not started")
    assert background[2] == alone[2]
    assert background[1] == "child exit 0"
    assert background[3] == {"fork": "_Forked", "spawn": "Popen"}[child]


def test_no_fork_while_another_thread_runs():
    """A fork copies only the thread that forks, so a lock another thread holds would stay
    locked in the child: with a second thread the child is a fresh interpreter instead."""
    import threading

    release = threading.Event()
    other = threading.Thread(target=release.wait)
    other.start()
    try:
        assert E._fork_child("claims") is None
    finally:
        release.set()
        other.join()


MISSION = """
from blfquad.studies import fly_mission, load_mission
for name in ("tray", "pipe"):
    fly_mission(load_mission(name, {"duration": 0.5}))
"""


@pytest.mark.slow
def test_a_warm_cache_compiles_nothing_more(tmp_path):
    """Flying and measuring missions in a second fresh process adds no file to Numba's cache:
    every compiled function is cached under a signature that does not depend on the process or
    on the order of first uses (a dispatcher passed as a plain argument is typed by its identity
    and was compiled, and cached again, in every process; a role compiled with its return type
    and called from Python by its argument types were two cache entries)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path), BLFQUAD_BACKGROUND="0")
    subprocess.run([sys.executable, "-c", MISSION], env=env, check=True, capture_output=True)
    first = {p.name for p in tmp_path.rglob("*.nb*")}
    subprocess.run([sys.executable, "-c", MISSION], env=env, check=True, capture_output=True)
    added = {p.name for p in tmp_path.rglob("*.nb*")} - first
    assert first and not added, sorted(added)


def test_only_importable_cached_functions_are_shared_with_the_child():
    from numba import njit

    from blfquad.models.quadrotor import quadrotor_post_step

    assert E._role_name(quadrotor_post_step, "post_step") == \
        "blfquad.models.quadrotor:quadrotor_post_step:post_step"
    local = njit(cache=True)(lambda x, pp: None)  # not importable by name in another process
    assert E._role_name(local, "post_step") is None
    assert E._role_name(njit(lambda x, pp: None), "post_step") is None  # no disk cache


def test_a_role_is_claimed_by_one_process_only(tmp_path, monkeypatch):
    monkeypatch.setattr(E, "_CLAIMS", str(tmp_path))
    assert E._claim("m:f:deriv")
    assert not E._claim("m:f:deriv")
    assert E._claim("m:g:deriv")


@pytest.mark.slow
def test_the_child_compiles_the_roles_the_parent_has_not_claimed(tmp_path):
    """The child's part of the shared roles (:func:`~blfquad.sim.engine._compile_claimed`)
    compiles into the cache the names still free and leaves the one the parent claimed."""
    claims, cache = tmp_path / "claims", tmp_path / "cache"
    claims.mkdir()
    mine = "blfquad.sim.engine:no_world:world"
    theirs = "blfquad.models.quadrotor:quadrotor_post_step:post_step"
    (claims / mine).mkdir()  # the parent's claim
    script = ("import sys\nfrom blfquad.sim import engine as E\n"
              "E._compile_claimed(sys.argv[1], sys.argv[2:])\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), BLFQUAD_BACKGROUND="0")
    subprocess.run([sys.executable, "-c", script, str(claims), mine, theirs], env=env,
                   check=True, capture_output=True)
    cached = {p.name for p in cache.rglob("*.nbi")}
    assert any("quadrotor_post_step" in n for n in cached), sorted(cached)
    assert not any("no_world" in n for n in cached), sorted(cached)
    assert (claims / theirs).is_dir()


def test_a_helpers_name_carries_its_argument_types_tuples_of_floats_included():
    from numba import types

    from blfquad.scenarios.world import CHECK_HELPERS

    for fn, args in CHECK_HELPERS:
        name = E._helper_name(fn, args)
        codes = name.split(":")[3].split(",")
        assert tuple(E._arg_type(c) for c in codes) == tuple(args), name
    assert E._arg_code(types.UniTuple(types.float64, 14)) == "T14"
    assert E._arg_code(types.UniTuple(types.int64, 3)) is None  # not one the child can name
    assert E._helper_name(CHECK_HELPERS[0][0], (types.unicode_type,)) is None


def _queued(claims, *lines, close=True):
    (claims / E._QUEUE).write_text("".join(lines))
    if close:
        (claims / E._CLOSED).touch()


def test_the_child_compiles_what_is_queued_after_it_started_until_the_queue_closes(
        tmp_path, monkeypatch):
    """A child started before the run was known (a mission's check) takes the run's names from
    the claims folder's queue: whole lines only (a line still being written is not read), and
    not those the parent claimed; it leaves once the parent has closed the queue."""
    monkeypatch.setattr(E, "_CLAIMS", None)  # the child's claims folder, set by the call below
    E.no_world.compile(E.WORLD_SIG.args)
    from blfquad.models.quadrotor import quadrotor_post_step

    quadrotor_post_step.compile(E.POST_STEP_SIG.args)
    mine = "blfquad.sim.engine:no_world:world"
    theirs = "blfquad.models.quadrotor:quadrotor_post_step:post_step"
    (tmp_path / mine).mkdir()  # the parent's claim
    _queued(tmp_path, mine + "\n", theirs + "\n", "blfquad.sim.engine:no_cont")
    E._follow_queue(str(tmp_path))
    assert (tmp_path / theirs / "done").exists()
    assert not (tmp_path / mine / "done").exists()
    assert not any(p.name.startswith("blfquad.sim.engine:no_cont") for p in tmp_path.iterdir())


def test_a_run_queued_for_the_child_lists_its_helpers_kernel_and_roles(tmp_path, monkeypatch):
    """The order of a run handed to the child (at its start, or later to one started before the
    run was known): the helpers from the end of their list, the kernel, then the roles, none
    compiled here already, and a kernel only once (the batch kernel's child compiles the
    engine too); the child compiles a kernel line as a kernel, unclaimed, in the queue's
    order."""
    from blfquad.controllers.robust import STEP_HELPERS

    monkeypatch.setattr(E, "_CLAIMS", str(tmp_path))
    monkeypatch.setattr(E, "_KERNELS_QUEUED", set())
    monkeypatch.setattr(E, "_ROLE_CHECKED", set())  # no role compiled here yet
    (here,) = [h for h in STEP_HELPERS if h[0].__name__ == "rho_p_bound"]
    (other,) = [h for h in STEP_HELPERS if h[0].__name__ == "rho_q_bound"]
    here[0].compile(here[1])  # compiled here: not the child's
    E._queue([(E.no_world, "world")], [other, here], "batch")
    lines = (tmp_path / E._QUEUE).read_text().split("\n")[:-1]
    theirs = [] if tuple(other[1]) in other[0].overloads else [E._helper_name(*other)]
    assert lines == [*theirs, "kernel:batch", "blfquad.sim.engine:no_world:world"]
    E._queue([], (), "loop")  # handed with the batch kernel already: nothing
    E._queue([(E.no_world, "world")], [here], "blocks")  # a later run: its new kernel only
    E._ROLE_CHECKED.add((E.no_world, "world"))
    E._queue([(E.no_world, "world")], [here], None)  # compiled here since: nothing
    assert (tmp_path / E._QUEUE).read_text().split("\n")[len(lines):] == [
        "kernel:blocks", "blfquad.sim.engine:no_world:world", ""]
    kernels = []
    monkeypatch.setattr(E, "_compile_kernel", kernels.append)
    monkeypatch.setattr(E, "_compile_claimed", lambda claims, names: None)
    (tmp_path / E._CLOSED).touch()
    E._follow_queue(str(tmp_path))
    assert kernels == ["batch", "blocks"]


def test_a_helper_compiled_here_before_is_not_waited_for(tmp_path, monkeypatch):
    """A second call with a child still running (a second mission's check, a second run of
    the law) finds the helper claimed by this process earlier, which leaves no "done" mark:
    compiled here, it is not waited for (the wait lasted until the child left)."""
    from blfquad.controllers.robust import STEP_HELPERS

    class Running:
        def poll(self):
            return None

    helpers = [h for h in STEP_HELPERS if h[0].__name__ == "rho_p_bound"]
    fn, args = helpers[0]
    fn.compile(args)
    (tmp_path / E._helper_name(fn, args)).mkdir()  # this process's claim, from before
    monkeypatch.setattr(E, "_BACKGROUND", Running())
    monkeypatch.setattr(E, "_CLAIMS", str(tmp_path))
    waited = []
    monkeypatch.setattr(E, "_await_claimed", lambda names, timeout=600.0: waited.append(names))
    E.compile_roles([], [], helpers)
    assert waited == []


def test_a_child_whose_queue_stays_open_leaves_after_the_idle_time(tmp_path, monkeypatch):
    monkeypatch.setattr(E, "QUEUE_IDLE_S", 0.05)
    monkeypatch.setattr(E, "_CLAIMS", None)
    _queued(tmp_path, close=False)
    E._follow_queue(str(tmp_path))  # returns: nothing queued for QUEUE_IDLE_S
    E._follow_queue(str(tmp_path / "gone"))  # the parent removed the folder: returns at once


def test_the_parent_closes_the_queue_before_it_waits_for_the_child(tmp_path, monkeypatch):
    seen = []

    class Child:
        def wait(self, timeout=None):
            seen.append((tmp_path / E._CLOSED).exists())  # else the child would idle on
            return 0

    monkeypatch.setattr(E, "_BACKGROUND", Child())
    monkeypatch.setattr(E, "_CLAIMS", str(tmp_path))
    E._await_background()
    assert seen == [True] and E._BACKGROUND is None and E._CLAIMS is None
    assert not tmp_path.exists()  # and removes the claims once the child is done


MISSION_CHECK = """
import sys
from blfquad.sim import engine as E
if sys.argv[1] == "two":
    E.idle_core = lambda: True
from blfquad.studies import load_mission
from blfquad.studies.flights import build_controllers, flight_kwargs
from blfquad.sim.simulate import simulate
mission = load_mission("pipe", {"duration": 0.5})
child = E._BACKGROUND
print("started at the check" if child is not None else "not started")
mission = load_mission("pipe", {"duration": 0.5})  # checked again, as the CLI does
res = simulate(**flight_kwargs(mission, build_controllers(mission, ["rsb"])["rsb"]))
E.finish_background()
print("child exit", None if child is None else child.returncode, E._BACKGROUND)
print(res.x.tobytes().hex()[:4000], res.x[-1].tolist(), res.outcome.message)
"""


@pytest.mark.slow
def test_a_first_mission_check_compiles_the_engine_beside_it_and_flies_the_same(tmp_path):
    """Fresh cache: a mission's check before flight starts the engine's compile in a second
    process (the check's helpers shared), which then takes the first flight's roles from its
    queue; the flight is the one compiled in one process to the bit."""
    outs = []
    for mode, extra in (("two", {}), ("one", {"BLFQUAD_BACKGROUND": "0"})):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / mode), **extra)
        outs.append(subprocess.run([sys.executable, "-c", MISSION_CHECK, mode], env=env,
                                   check=True, capture_output=True, text=True).stdout.split("\n"))
    two, one = outs
    assert (two[0], one[0]) == ("started at the check", "not started")
    assert two[1] == "child exit 0 None"
    assert two[2] == one[2]
    names = {p.name for p in (tmp_path / "two").rglob("*.nbi")}
    assert any("run_loop" in n for n in names) and any("world_clearance" in n for n in names)


def test_is_cached_tells_a_cached_function_from_an_uncompiled_or_stale_one(tmp_path, monkeypatch):
    import importlib
    import time

    from blfquad._cache import is_cached

    src = tmp_path / "stale_probe.py"
    body = "from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x + {}\n"
    src.write_text(body.format(1.0))
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("stale_probe")
    assert is_cached(mod.f) is False  # nothing compiled yet
    assert mod.f(1.0) == 2.0
    assert is_cached(mod.f) is True
    time.sleep(1.1)  # a new modification time: the index's source stamp no longer matches
    src.write_text(body.format(2.0))
    mod = importlib.reload(mod)
    assert is_cached(mod.f) is False


def _thresholds_seen_while_compiling(fn) -> list[tuple[int, ...]]:
    """The collector's thresholds when each compile of ``fn``'s call tree starts."""
    import gc

    from numba.core import event

    seen = []

    class Watch(event.Listener):  # the compile event comes inside the lock blfquad listens to
        def on_start(self, ev):
            seen.append(gc.get_threshold())

        def on_end(self, ev):
            pass

    watch = Watch()
    event.register("numba:compile", watch)
    try:
        fn()
    finally:
        event.unregister("numba:compile", watch)
    return seen


def test_the_collector_is_lighter_while_numba_compiles_and_as_it_was_after():
    import gc

    from numba import njit
    from numba.core.errors import TypingError

    from blfquad import _cache

    @njit
    def inner(x):
        return x * 2.0

    @njit
    def outer(x):  # compiles inner inside its own compile (and lock hold): they nest
        return inner(x) + 1.0

    before = gc.get_threshold()
    assert before[0] < _cache.COMPILE_GC_YOUNG  # Python's default (700), as the test runs
    seen = _thresholds_seen_while_compiling(lambda: outer(1.0))
    assert len(seen) == 2 and all(s == (_cache.COMPILE_GC_YOUNG, *before[1:]) for s in seen)
    assert gc.get_threshold() == before

    @njit
    def refused(x):
        return x + "a"

    with pytest.raises(TypingError):  # a compile that fails puts Python's threshold back too
        _thresholds_seen_while_compiling(lambda: refused(1.0))
    assert gc.get_threshold() == before


def test_the_collectors_setting_is_left_alone_when_off_or_asked():
    import gc

    from numba import njit

    from blfquad import _cache

    before = gc.get_threshold()
    try:
        gc.set_threshold(0)  # automatic collection turned off by the user: it stays off
        assert _thresholds_seen_while_compiling(lambda: njit(lambda x: x - 1.0)(1.0)) \
            == [(0, *before[1:])]
        gc.set_threshold(*before)
        _cache.lighten_gc_while_compiling(None)  # Python's own, as the bench compares
        assert _thresholds_seen_while_compiling(lambda: njit(lambda x: x - 2.0)(1.0)) \
            == [before]
    finally:
        gc.set_threshold(*before)
        _cache.lighten_gc_while_compiling()
    assert gc.get_threshold() == before


def test_the_collector_is_lighter_while_numba_holds_its_lock_across_threads():
    """Cache loads hold Numba's compiler lock too.  Holds nest; a thread that holds it sees the
    raised threshold, and Python's is back once the last holder (here one that waited for the
    lock while this thread held it) lets go."""
    import gc
    import threading
    import time

    from numba.core.compiler_lock import global_compiler_lock

    from blfquad._cache import COMPILE_GC_YOUNG

    before = gc.get_threshold()
    seen = []

    def other():
        with global_compiler_lock:
            seen.append(gc.get_threshold()[0])

    with global_compiler_lock:
        assert gc.get_threshold()[0] == COMPILE_GC_YOUNG
        with global_compiler_lock:  # re-entrant
            pass
        assert gc.get_threshold()[0] == COMPILE_GC_YOUNG
        waiter = threading.Thread(target=other)
        waiter.start()
        time.sleep(0.05)  # the other thread is now waiting for the lock
    waiter.join()
    assert seen == [COMPILE_GC_YOUNG]
    assert gc.get_threshold() == before


AHEAD = """
import hashlib, os, sys
import numpy as np
from blfquad.sim import engine as E
if sys.argv[1] == "two":
    E.idle_core = lambda: True
from blfquad.controllers.registry import QUADROTOR_CONTROLLERS
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.references.quadrotor import HoverReference
from blfquad.sim.simulate import compile_ahead, simulate
plant = QuadrotorPlant("pelican")
def run(law):
    return dict(plant=plant, controller=QUADROTOR_CONTROLLERS[law](),
                reference=HoverReference((0.0, 0.0, 1.0)),
                x0=plant.hover_state(np.array([0.1, 0.0, 1.0])), duration=0.3)
compile_ahead([run("rsb")])
claims = E._CLAIMS
print("ahead", E._BACKGROUND is not None)
geo, rsb = simulate(**run("geometric")), simulate(**run("rsb"))
mark = os.path.join(str(claims), "blfquad.controllers.robust:static_robust_body:ctrl", "done")
print("step compiled there", os.path.exists(mark))
E.finish_background()
started = []
begin = E.compile_in_background
def watch(*args, **kwargs):
    begin(*args, **kwargs)
    started.append(E._BACKGROUND is not None)
E.compile_in_background = watch
adaptive = simulate(**run("rsb-adaptive"))  # the engine is loaded: a child for its new helpers
E.finish_background()
print("later law", started[:1])
print([hashlib.sha256(r.x.tobytes() + r.u.tobytes()).hexdigest() for r in (geo, rsb, adaptive)])
"""


@pytest.mark.slow
def test_runs_handed_ahead_and_a_later_laws_helpers_compile_beside_and_fly_the_same(tmp_path):
    """Fresh cache: a run handed ahead (``compile_ahead``) has its law's step compiled by the
    second process while this one flies another law, and a later law whose helpers are not
    compiled gets a second process for them although the engine is loaded; every flight is
    the one compiled in one process, to the bit."""
    outs = []
    for mode, extra in (("two", {}), ("one", {"BLFQUAD_BACKGROUND": "0"})):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / mode), **extra)
        outs.append(subprocess.run([sys.executable, "-c", AHEAD, mode], env=env, check=True,
                                   capture_output=True, text=True).stdout.split("\n"))
    two, one = outs
    assert two[:3] == ["ahead True", "step compiled there True", "later law [True]"]
    assert one[:3] == ["ahead False", "step compiled there False", "later law [False]"]
    assert two[3] == one[3]
