"""The first flight of a fresh installation compiles the engine in a second process."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from blfquad.background import idle_core
from blfquad.sim import engine as E

FLIGHT = """
import numpy as np
from blfquad.sim import engine as E
from blfquad.models.quadrotor import QuadrotorPlant
from blfquad.controllers.geometric import GeometricController
from blfquad.references.quadrotor import HoverReference
from blfquad.sim.simulate import RunSpec, prepare, _fly, _finish
plant = QuadrotorPlant("pelican")
ref = HoverReference((0.0, 0.0, 1.0))
kw = dict(plant=plant, controller=GeometricController(), reference=ref,
          x0=plant.hover_state(np.array([0.1, 0.0, 1.0])), duration=0.5)
run = prepare(RunSpec(**kw))
child = E._BACKGROUND
print("started" if child is not None else "not started")
(n,) = _fly([run], 1)
print("child exit", None if child is None else child.returncode)
print(_finish(run, n).x[-1, 2])
"""


def _fly_fresh(cache_dir, **env) -> list[str]:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), **env)
    out = subprocess.run([sys.executable, "-c", FLIGHT], env=env, check=True,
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
@pytest.mark.skipif(not idle_core(), reason="no idle core: no compile runs beside another")
def test_an_empty_cache_compiles_the_engine_in_a_child_with_the_same_flight(tmp_path):
    """Fresh cache: the child compiles the engine (exit 0) and the flight is the one flown with
    the compile in this process (``BLFQUAD_BACKGROUND=0``), to the bit."""
    background = _fly_fresh(tmp_path / "a")
    alone = _fly_fresh(tmp_path / "b", BLFQUAD_BACKGROUND="0")
    assert alone[0] == "not started"
    assert background[2] == alone[2]
    if background[0] != "started":  # the machine's load rose meanwhile
        pytest.skip("no core was idle when the flight started")
    assert background[1] == "child exit 0"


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
