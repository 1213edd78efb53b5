"""Results kept across runs (``_cache.kept``): used again only for the same inputs, code and
file contents; a designed reading read back is the one computed afresh."""

from __future__ import annotations

import os
import pickle
import shutil

import pytest

from blfquad import _cache
from blfquad.config import read_toml


@pytest.fixture
def keep(tmp_path, monkeypatch):
    folder = tmp_path / "kept"
    monkeypatch.setenv("BLFQUAD_RESULT_CACHE", str(folder))
    return folder


def _counting(value):
    calls = []

    def compute():
        calls.append(1)
        return value

    return compute, calls


def test_a_result_is_computed_once_and_read_back(keep):
    compute, calls = _counting({"gain": 1.5, "rows": [1, 2]})
    assert _cache.kept("k", {"a": 1}, compute) == {"gain": 1.5, "rows": [1, 2]}
    assert _cache.kept("k", {"a": 1}, compute) == {"gain": 1.5, "rows": [1, 2]}
    assert len(calls) == 1
    assert len(list((keep / "k").glob("*.pickle"))) == 1


def test_other_inputs_kind_or_code_compute_again(keep, monkeypatch):
    compute, calls = _counting(3)
    _cache.kept("k", {"a": 1}, compute)
    _cache.kept("k", {"a": 2}, compute)
    _cache.kept("other", {"a": 1}, compute)
    monkeypatch.setattr(_cache, "code_stamp", lambda: "an edited source tree")
    _cache.kept("k", {"a": 1}, compute)
    assert len(calls) == 4


def test_a_changed_file_read_while_computing_computes_again(keep, tmp_path):
    f = tmp_path / "m.toml"
    f.write_text("mass = 1.0\n")
    calls = []

    def compute():
        calls.append(1)
        return read_toml(f)["mass"]

    assert _cache.kept("k", {}, compute) == 1.0
    assert _cache.kept("k", {}, compute) == 1.0 and len(calls) == 1
    f.write_text("mass = 2.0\n")
    assert _cache.kept("k", {}, compute) == 2.0 and len(calls) == 2
    f.unlink()
    with pytest.raises(Exception, match="no such file"):
        _cache.kept("k", {}, compute)


def test_a_file_changed_while_computing_is_kept_as_it_was_read(keep, tmp_path):
    """The entry holds the digest of what the computation read, not of the file at the end."""
    f = tmp_path / "m.toml"
    f.write_text("mass = 1.0\n")

    def compute():
        mass = read_toml(f)["mass"]
        f.write_text("mass = 2.0\n")  # edited while the computation goes on
        return mass

    assert _cache.kept("k", {}, compute) == 1.0
    assert _cache.kept("k", {}, lambda: read_toml(f)["mass"]) == 2.0


def test_a_nested_result_passes_its_files_to_the_one_around_it(keep, tmp_path):
    f = tmp_path / "m.toml"
    f.write_text("mass = 1.0\n")
    inner = lambda: read_toml(f)["mass"]  # noqa: E731
    _cache.kept("inner", {}, inner)  # kept first: the outer one reads it back
    outer = lambda: 10 * _cache.kept("inner", {}, inner)  # noqa: E731
    assert _cache.kept("outer", {}, outer) == 10.0
    f.write_text("mass = 3.0\n")
    assert _cache.kept("outer", {}, outer) == 30.0


def test_a_broken_entry_or_a_failed_compute_keeps_nothing_wrong(keep):
    compute, calls = _counting(7)
    _cache.kept("k", {}, compute)
    (entry,) = (keep / "k").glob("*.pickle")
    entry.write_bytes(b"not a pickle")
    assert _cache.kept("k", {}, compute) == 7 and len(calls) == 2
    assert pickle.loads(entry.read_bytes())["value"] == 7  # written again

    def fails():
        raise ValueError("bad input")

    with pytest.raises(ValueError, match="bad input"):
        _cache.kept("k", {"x": 1}, fails)
    assert len(list((keep / "k").glob("*.pickle"))) == 1


def test_keeping_off_unwritable_or_unkeyable_computes_every_time(keep, monkeypatch, tmp_path):
    compute, calls = _counting(5)
    _cache.kept("k", {"f": object()}, compute)  # not JSON: no key
    monkeypatch.setenv("BLFQUAD_RESULT_CACHE", "0")
    _cache.kept("k", {}, compute)
    _cache.kept("k", {}, compute)
    assert len(calls) == 3
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setenv("BLFQUAD_RESULT_CACHE", str(blocked))  # a file, not a folder
    assert _cache.kept("k", {}, compute) == 5


def test_the_oldest_results_beyond_the_limit_are_dropped(keep, monkeypatch):
    monkeypatch.setattr(_cache, "KEPT_PER_KIND", 3)
    for i in range(5):
        _cache.kept("k", {"i": i}, lambda: i)
    assert len(list((keep / "k").glob("*.pickle"))) == 3


def test_a_designed_reading_read_back_is_the_one_computed_afresh(keep, monkeypatch, tmp_path):
    from blfquad.studies import readings

    fresh = readings.designed("ring", controllers=["rsb"])  # computes and keeps
    monkeypatch.setattr(readings, "design_mission", lambda *a, **k: pytest.fail("designed"))
    back = readings.designed("ring", controllers=["rsb"])
    assert back.overrides == fresh.overrides and back.changes == fresh.changes
    assert back.design.results["rsb"].gains == fresh.design.results["rsb"].gains
    monkeypatch.setenv("BLFQUAD_RESULT_CACHE", "0")
    with pytest.raises(pytest.fail.Exception):
        readings.designed("ring", controllers=["rsb"])


def test_a_mission_s_own_vehicle_file_is_part_of_its_kept_design(keep, tmp_path, monkeypatch):
    """The vehicle a user's mission names is read (or found read before, in this process) while
    the design computes, so an edit of it is a new design."""
    from blfquad.models.quadrotor import _VEHICLES, load_vehicle
    from blfquad.studies import readings

    vehicle = tmp_path / "mine.toml"
    shutil.copy(str(_VEHICLES / "pelican.toml"), vehicle)
    load_vehicle(vehicle)  # in this process's vehicle cache before the design starts
    mission = tmp_path / "ring.toml"
    text = readings.scenario_path("ring").read_text()
    assert 'vehicle = "pelican"' in text
    mission.write_text(text.replace('vehicle = "pelican"', f'vehicle = "{vehicle}"'))
    monkeypatch.chdir(tmp_path)
    first = readings.designed(mission, controllers=["rsb"])
    (entry,) = (keep / "designs").glob("*.pickle")
    assert os.path.abspath(vehicle) in pickle.loads(entry.read_bytes())["files"]
    text = vehicle.read_text()
    assert "mass = 1.055 " in text
    vehicle.write_text(text.replace("mass = 1.055 ", "mass = 1.255 "))
    second = readings.designed(mission, controllers=["rsb"])
    assert second.design.nominal["mass"] != first.design.nominal["mass"]
