"""Whether a core is idle for background work, and the work beside: the engine's first compile and
the designed readings of `blfquad reproduce` in a second process."""
from __future__ import annotations

import multiprocessing
import os

import pytest

from blfquad import background as B


def test_the_switch_keeps_everything_here(monkeypatch):
    monkeypatch.setenv("BLFQUAD_BACKGROUND", "0")
    assert not B.idle_core()


def test_a_busy_machine_has_no_idle_core(monkeypatch):
    monkeypatch.delenv("BLFQUAD_BACKGROUND", raising=False)
    monkeypatch.setattr(B, "cores", lambda: 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (1.6, 1.0, 1.0))
    assert not B.idle_core()
    monkeypatch.setattr(os, "getloadavg", lambda: (1.2, 1.0, 1.0))  # this process's own ~1
    assert B.idle_core()
    monkeypatch.setattr(B, "cores", lambda: 1)
    assert not B.idle_core()


# --- Beside: pure calls computed in a second process --------------------------------------------
def _where(x):
    """``(x², pid)``: the result, and which process computed it."""
    return x * x, os.getpid()


def _dies_in_a_child(x):
    """Kills the second process; in the main process a plain call."""
    if multiprocessing.parent_process() is not None:
        os._exit(3)
    return 2 * x


def _fails(x):
    raise ValueError(f"bad x {x!r}")


def test_beside_computes_in_a_second_process_what_a_call_here_gives(monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: True)
    with B.Beside() as beside:
        got = [beside.submit(_where, x) for x in (3, 4)]
        (a, pid_a), (b, pid_b) = got[0](), got[1]()
    assert (a, b) == (9, 16)
    assert pid_a == pid_b != os.getpid()  # one second process for both


def test_beside_without_an_idle_core_or_disabled_calls_here(monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: False)
    assert B.Beside().submit(_where, 5)() == (25, os.getpid())
    monkeypatch.setattr(B, "idle_core", lambda: True)
    assert B.Beside(enabled=False).submit(_where, 5)() == (25, os.getpid())


def test_beside_gives_the_call_its_own_error_and_survives_a_dead_process(monkeypatch):
    monkeypatch.setattr(B, "idle_core", lambda: True)
    with B.Beside() as beside:
        with pytest.raises(ValueError, match="bad x 7"):
            beside.submit(_fails, 7)()
        # the second process dies: the call is made here, and so is every later one
        assert beside.submit(_dies_in_a_child, 21)() == 42
        assert beside.submit(_where, 2)() == (4, os.getpid())
