"""Progress that reads well in a terminal and in a log (issue #28, item 1): plain lines and no
``\\r`` when stderr is not a terminal, what Numba compiles while it compiles with an estimate
of the time left, and a flight's progress read beside the engine without changing a number."""

from __future__ import annotations

import io

import numpy as np
import pytest
from numba import njit
from numpy.testing import assert_array_equal

from blfquad.progress import (
    Compiled,
    CompileWatch,
    FlightLine,
    LineProgress,
    bar,
    estimate_left,
    planned,
)


def test_line_progress_writes_one_plain_line_per_step():
    out = io.StringIO()
    p = LineProgress(3, unit="step", file=out, every=float("inf"))
    for what in ("pipe: flying", "pipe: tables", "pipe: claims"):
        p.set_description_str(what)
        p.update(1)
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue()
    assert [ln.split(":")[0] for ln in lines] == ["pipe"] * 4
    assert lines[0].startswith("pipe: flying: 0/3 steps") and lines[-1].startswith(
        "pipe: claims: 3/3 steps")


def test_a_log_gets_plain_lines_a_terminal_gets_tqdm():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    assert isinstance(bar(5, file=io.StringIO()), LineProgress)
    assert not isinstance(bar(5, file=Tty()), LineProgress)


def test_reproduce_and_campaign_progress_in_a_log_hold_no_carriage_return(monkeypatch):
    from blfquad.campaigns import runner
    from blfquad.thesis.reproduction import _Progress

    err = io.StringIO()
    monkeypatch.setattr("sys.stderr", err)
    prog = _Progress(2, True)  # the reproduce bar itself
    prog.doing("manipulator-sym: flying BLF and PID")
    prog.step()
    prog.doing("manipulator-sym: tables and figures")
    prog.step()
    prog.close()
    flights = runner._progress(4, 0, True)  # noqa: SLF001
    for _ in range(4):
        flights.update(1)
    flights.close()
    text = err.getvalue()
    assert "\r" not in text
    assert "manipulator-sym: tables and figures: 1/2 steps" in text
    assert "flights: 4/4 flights" in text  # the last line, whatever the interval


def test_the_estimate_follows_the_pace_of_the_compiles_done():
    plan = [("a", 2.0), ("b", 4.0)]
    assert estimate_left(plan, [], factor=1.5) == pytest.approx(9.0)  # before: profile x factor
    # "a" took twice its profile time here: "b" is expected to as well (no prior weight) ...
    assert estimate_left(plan, [Compiled("a", 4.0, 0)], 1.5, prior=0.0) == pytest.approx(8.0)
    # ... or between the probe's 1.5 and that pace, by their weights (2 s here, 10 s prior)
    assert estimate_left(plan, [Compiled("a", 4.0, 0)], 1.5, prior=10.0) == pytest.approx(
        4.0 * (4.0 + 15.0) / 12.0)
    assert estimate_left(plan, [Compiled("a", 4.0, 0), Compiled("b", 7.0, 0)], 1.0) == 0.0
    assert planned({"kinds": {"x": plan, "y": [["b", 9.0], ["c", 1.0]]}}, ["x", "y"]) == [
        ("a", 2.0), ("b", 4.0), ("c", 1.0)]  # a function shared by two kinds compiles once


def test_the_watch_names_each_compile_and_counts_its_callees():
    def inner(x):
        return x * 2.0 + 1.0

    inner_jit = njit(inner)

    def outer(x):
        return inner_jit(x) - 1.0

    outer_jit = njit(outer)
    out = io.StringIO()
    name = f"{__name__.removeprefix('blfquad.')}.{outer.__qualname__}"
    with CompileWatch([(name, 0.5), ("later", 1.0)], factor=1.0, file=out) as w:
        assert outer_jit(1.0) == 2.0
    (top,) = w.table()
    assert top[0] == name and top[1] > 0 and top[2] == 1  # inner compiled inside outer
    text = out.getvalue()
    assert "\r" not in text
    assert text.startswith(f"compiling 1/2: {name}, about ")


def test_compiles_made_in_the_second_process_count_as_done_and_share_the_time_left():
    """A first run's second process compiles part of the plan (``beside``, as
    :func:`blfquad.sim.engine.compiled_beside` reports it): those count as done, and the time
    left is shared by the two processes until the second has run and left."""
    plan = [("a", 2.0), ("b", 4.0), ("c", 1.0)]
    assert estimate_left(plan, [], factor=1.0, elsewhere={"b"}) == pytest.approx(3.0)
    states = iter([({"b"}, True), (set(), False)])  # running, then gone
    out = io.StringIO()
    w = CompileWatch(plan, factor=1.0, file=out, beside=lambda: next(states), share=2)
    w._show("a")  # "b" done there: 2nd of 3, (2 + 1) s shared by two
    w._show("c")  # gone: "b" still done, "a" still to do here, (2 + 1) s alone
    assert out.getvalue().split("\n")[:2] == ["compiling 2/3: a, about 2 s left",
                                                "compiling 2/3: c, about 3 s left"]


@pytest.fixture(scope="module")
def circle_runs():
    from blfquad.controllers.geometric import GeometricController
    from blfquad.models.quadrotor import QuadrotorPlant
    from blfquad.references.quadrotor import CircleReference
    from blfquad.sensors.state import QuadrotorSensor

    plant = QuadrotorPlant("pelican")
    ref = CircleReference(radius=1.0, angular_rate=0.8)
    return [dict(plant=plant, controller=GeometricController(), reference=ref,
                 x0=plant.hover_state(ref.evaluate(0.0)[:3] + 0.02 * k), duration=30.0,
                 sensor=QuadrotorSensor(std_position=0.01), seed=k) for k in range(2)]


def test_watching_flights_reports_progress_and_changes_no_number(circle_runs):
    from blfquad.sim.simulate import simulate, simulate_batch, watch_flights

    plain = [simulate(**kw) for kw in circle_runs]
    batch = simulate_batch(circle_runs)
    seen = []
    with watch_flights(lambda d, tot, wall: seen.append((d, tot, wall)), every=0.002):
        watched = [simulate(**kw) for kw in circle_runs]
        watched_batch = simulate_batch(circle_runs)
    for a, b in zip(plain, watched):
        for k in ("t", "x", "u", "e"):
            assert_array_equal(getattr(a, k), getattr(b, k))
    assert_array_equal(batch.x, watched_batch.x)
    assert_array_equal(batch.u, watched_batch.u)
    done = np.array([d for d, _, _ in seen])
    totals = {t for _, t, _ in seen}
    assert totals >= {30.0, 60.0}  # one run, then the batch of two
    assert np.any((done > 0) & (done < 30.0))  # seen in the middle of a flight
    assert all(d <= t for d, t, _ in seen)


def test_the_flight_line_in_a_log_is_plain_and_silent_for_short_flights():
    out = io.StringIO()
    line = FlightLine(out, after=1.0, every=0.0)
    line(2.0, 20.0, 0.5)  # a short flight so far: nothing
    line(5.0, 20.0, 1.0)
    line(10.0, 20.0, 2.0)
    line(20.0, 20.0, 4.0)  # the end: nothing more
    assert out.getvalue().splitlines() == [
        "flying: 5.0 of 20.0 s simulated (25%), about 3 s left",
        "flying: 10.0 of 20.0 s simulated (50%), about 2 s left"]


def test_the_first_run_is_told_from_numbas_own_cache_folder(tmp_path, monkeypatch):
    """With NUMBA_CACHE_DIR set Numba writes there alone, so an engine compiled beside the
    source (by runs without it) does not make a first run with it look warm."""
    from blfquad._cache import PACKAGE, cache_subpath
    from blfquad.thesis.cli import compiled_cache_present

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert not compiled_cache_present()
    folder = tmp_path / cache_subpath(PACKAGE / "sim" / "engine.py")  # where Numba puts it
    folder.mkdir()
    (folder / "engine.other-519.py311.nbi").touch()  # another function's index
    assert not compiled_cache_present()
    (folder / "engine.run_loop-519.py311.nbi").touch()
    assert compiled_cache_present()
