"""Whether a core is idle for background work (the engine's first compile in a second process)."""
from __future__ import annotations

import os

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
