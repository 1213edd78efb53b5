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
print("child exit", None if child is None else child.returncode)
print(_finish(run, n).x[-1, 2])
print(type(child).__name__)
"""


def _fly_fresh(cache_dir, law="geometric", *flags, **env) -> list[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), **env)
    out = subprocess.run([sys.executable, "-c", FLIGHT, law, *flags], env=env, check=True,
                         capture_output=True, text=True)
    return out.stdout.split("\n")


def test_a_cached_engine_starts_no_child():
    E.compiled_loop()  # cached in this process
    E.compile_in_background()
    assert E._BACKGROUND is None


def test_a_failed_child_leaves_the_compile_here(monkeypatch):
    failed = subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"])
    monkeypatch.setattr(E, "_BACKGROUND", failed)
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
        assert E._fork_child(["claims", "--"], "loop") is None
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
