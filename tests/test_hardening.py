"""Hardening (issue #13): bad input ends in one clean error, never a crash, hang or traceback."""

from __future__ import annotations

import numpy as np
import pytest

from blfquad.controllers import registry
from blfquad.controllers.blf import SymmetricBLF


# --- Controller.update validates before calling compiled code ----------------------------------
@pytest.fixture(scope="module")
def quad_controllers():
    from blfquad.studies import build_controller, load_mission

    m = load_mission("pipe", {})
    # the firmware's (cf-..., registered with a firmware tree) fly only a Crazyflie and need the
    # tree: tests/test_crazyflie_firmware.py holds them to the same checks
    return {name: build_controller(m, name, {}) for name in registry.QUADROTOR_CONTROLLERS
            if not name.startswith("cf-")}


def _hover():
    y = np.zeros(13)
    y[6] = 1.0
    return y, np.zeros(18)


BAD_MEASUREMENTS = [
    ("short", [0.0] * 3, "shape"),
    ("long", np.ones(14), "shape"),
    ("2-D", np.zeros((13, 1)), "shape"),
    ("empty", [], "shape"),
    ("zero quaternion", np.zeros(13), "zero norm"),
    ("nan", np.full(13, np.nan), "finite"),
    ("inf", np.r_[np.inf, np.zeros(5), 1.0, np.zeros(6)], "finite"),
    ("object", np.array([object()] * 13), "dtype"),
    ("strings", ["a"] * 13, "dtype"),
]


@pytest.mark.parametrize("case,value,what", BAD_MEASUREMENTS, ids=[c[0] for c in BAD_MEASUREMENTS])
def test_update_refuses_a_bad_measurement(quad_controllers, case, value, what):
    _, r = _hover()
    for name, ctrl in quad_controllers.items():
        with pytest.raises(ValueError, match=what) as info:
            ctrl.update(0.0, value, r)
        assert "measurement" in str(info.value), name


@pytest.mark.parametrize("value", [np.zeros(3), np.zeros((18, 2)), [], np.full(18, np.inf)])
def test_update_refuses_a_bad_reference(quad_controllers, value):
    y, _ = _hover()
    for ctrl in quad_controllers.values():
        with pytest.raises(ValueError, match="reference"):
            ctrl.update(0.0, y, value)


def test_update_casts_float32_and_int_and_non_contiguous(quad_controllers):
    y, r = _hover()
    for ctrl in quad_controllers.values():
        ref = ctrl.update(0.0, y, r).values
        wide = np.zeros((13, 2))
        wide[:, 0] = y
        ctrl.reset()
        np.testing.assert_allclose(ctrl.update(0.0, y.astype(np.float32), r.astype(int)).values,
                                   ref)
        ctrl.reset()
        np.testing.assert_allclose(ctrl.update(0, wide[:, 0], r).values, ref)
        assert np.all(np.isfinite(ref))
        with pytest.raises(ValueError, match="t must be finite"):
            ctrl.update(float("nan"), y, r)


def test_update_euler_lagrange_lengths():
    ctrl = SymmetricBLF(kb=0.06)
    with pytest.raises(ValueError, match="shape"):
        ctrl.update(0.0, [0.0, 0.0], np.zeros(6))
    with pytest.raises(ValueError, match="finite"):
        ctrl.update(0.0, [0.0, np.nan, 0.0, 0.0], np.zeros(6))


# --- the command line: one clean line, the right exit code -------------------------------------
def _cli(capsys, *argv):
    from blfquad.cli import main

    code = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err


BAD_SWEEPS = [
    (["--vary", "start.dvx=normal:nan,1"], "vary.start.dvx"),
    (["--vary", "start.dvx=normal:0,inf"], "vary.start.dvx"),
    (["--vary", "wind.direction=nan"], "vary.wind.direction"),
    (["--vary", "start.dvx=inf"], "vary.start.dvx"),
    (["--vary", "wind.speed=uniform:0,inf"], "vary.wind.speed"),
    (["--vary", "wind.speed=choice:1,nan"], "vary.wind.speed"),
    (["--runs", "100000000"], "runs"),
    (["--set", "rates.physics=100000000"], "rates.physics"),
    (["--set", "rates.physics=9223372036854775000"], "rates.physics"),
    (["--set", "rates.physics=true"], "physics"),
    (["--duration", "1e6"], "duration"),
    (["--set", "duration=1e12"], "duration"),
    (["--set", "nominal.inertia=[nan,1,1]"], "nominal.inertia"),
    (["--set", "start.position=[nan,0,0]"], "start.position"),
    (["--controllers", ",,"], "--controllers"),
    (["--controllers", "rsb,rsb"], "--controllers"),
    (["--scheduler", "garbage://x"], "--scheduler"),
    (["--out", ""], "--out"),
]


@pytest.mark.parametrize("extra,field", BAD_SWEEPS, ids=[" ".join(c[0]) for c in BAD_SWEEPS])
def test_bad_sweep_input_is_one_line_exit_2(capsys, tmp_path, extra, field):
    argv = ["sweep", "pipe", "--runs", "2", "--out", tmp_path / "o", *extra]
    code, err = _cli(capsys, *argv)
    assert code == 2, err
    assert field in err, err
    assert not (tmp_path / "o").exists()


def _campaign_file(tmp_path, scenario, **fields):
    lines = [f'{k} = {v}' for k, v in {"name": '"c"', "runs": 2, "seed": 1,
                                        "controllers": '["rsb"]', **fields}.items()]
    path = tmp_path / "c.toml"
    path.write_text(f'scenario = "{scenario}"\n' + "\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("kind", ["folder", "binary", "bad-toml", "fifo"])
def test_campaign_scenario_that_is_not_a_scenario(capsys, tmp_path, kind):
    import os

    target = tmp_path / "scen.toml"
    if kind == "folder":
        target.mkdir()
    elif kind == "binary":
        target.write_bytes(bytes(range(256)) * 4)
    elif kind == "bad-toml":
        target.write_text("name = \n[[[")
    else:
        os.mkfifo(target)
    code, err = _cli(capsys, "sweep", _campaign_file(tmp_path, target), "--out", tmp_path / "o")
    assert code == 2, err
    assert "scen.toml" in err and len(err.strip().splitlines()) == 1, err
    # the same file as the campaign itself
    code, err = _cli(capsys, "sweep", target, "--out", tmp_path / "o")
    assert code == 2, err
    code, err = _cli(capsys, "run", target, "--out", tmp_path / "o")
    assert code == 2, err


@pytest.mark.parametrize("name", ['"/abs/path"', '"../../../x"', '""', '".hidden"', '"a/b"'])
def test_campaign_name_cannot_escape_the_results_folder(capsys, tmp_path, name):
    code, err = _cli(capsys, "sweep", _campaign_file(tmp_path, "pipe", name=name))
    assert code == 2 and "name" in err, err


@pytest.mark.parametrize("fields,what", [({"controllers": "[]"}, "controllers"),
                                         ({"controllers": '["rsb", "rsb"]'}, "controllers"),
                                         ({"runs": "true"}, "runs"),
                                         ({"runs": 0}, "runs"),
                                         ({"chunk_size": -1}, "chunk_size")])
def test_campaign_nonsense_is_refused(capsys, tmp_path, fields, what):
    code, err = _cli(capsys, "sweep", _campaign_file(tmp_path, "pipe", **fields))
    assert code == 2 and what in err, err


def test_run_refuses_nonsense(capsys, tmp_path):
    for extra, what in ([["--set", "controllers=[]"], "controllers"],
                        [["--set", 'controllers=["rsb","rsb"]'], "controllers"],
                        [["--controllers", ",,"], "--controllers"],
                        [["--out", ""], "--out"],
                        [["--set", "waypoints=[{t=0,position=[0,0,1]},{t=1,position=[1e300,0,0]}]"],
                         "waypoints"]):
        code, err = _cli(capsys, "run", "pipe", "--out", tmp_path / "o", *extra)
        assert code == 2 and what in err, (extra, err)


# --- the results folder ------------------------------------------------------------------------
def _sweep(capsys, out, *extra):
    return _cli(capsys, "sweep", "pipe", "--runs", "2", "--controllers", "rsb", "--duration",
                "0.2", "--workers", "1", "--no-progress", "--no-figures", "--out", out, *extra)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished 2-run campaign (its folder is copied by the tests that damage it)."""
    from blfquad.cli import main

    out = tmp_path_factory.mktemp("campaign") / "out"
    assert main(["sweep", "pipe", "--runs", "2", "--controllers", "rsb", "--duration", "0.2",
                 "--workers", "1", "--no-progress", "--no-figures", "--chunk-size", "1",
                 "--out", str(out)]) == 0
    return out


def _copy(finished, tmp_path):
    import shutil

    dst = tmp_path / "out"
    shutil.copytree(finished, dst)
    return dst


def test_manifest_holds_a_checksum_per_chunk(finished):
    import json

    from blfquad.campaigns.runner import file_sha256

    sums = json.loads((finished / "campaign.json").read_text())["chunks"]
    chunks = sorted((finished / "chunks").glob("*.parquet"))
    assert len(chunks) == 2 and sorted(sums) == [p.name for p in chunks]
    assert all(sums[p.name] == file_sha256(p) for p in chunks)


@pytest.mark.parametrize("damage", ["flip", "rewrite"])
def test_damaged_chunk_is_named_on_resume_and_replay(capsys, finished, tmp_path, damage):
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    out = _copy(finished, tmp_path)
    (out / "runs.parquet").unlink()
    chunk = sorted((out / "chunks").glob("*.parquet"))[0]
    if damage == "flip":
        data = bytearray(chunk.read_bytes())
        data[len(data) // 3] ^= 0xFF
        chunk.write_bytes(bytes(data))
    else:  # valid Parquet, one value changed
        t = pq.read_table(chunk)
        i = t.column_names.index("max_peak_ratio")
        t = t.set_column(i, "max_peak_ratio", pc.add(t.column(i), 1.0))
        pq.write_table(t, chunk)
    code, err = _sweep(capsys, out, "--chunk-size", "1")
    assert code == 1 and chunk.name in err and "damaged" in err, err
    code, err = _cli(capsys, "replay", out, "--run", "0", "--out", tmp_path / "r")
    assert code == 1 and chunk.name in err, err


def test_a_second_writer_is_refused_with_the_pid(capsys, finished, tmp_path):
    import fcntl
    import os

    out = _copy(finished, tmp_path)
    fd = os.open(out / ".lock", os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.pwrite(fd, b"424242\n", 0)
        code, err = _sweep(capsys, out, "--chunk-size", "1")
        assert code == 1 and "424242" in err and "in use" in err, err
    finally:
        os.close(fd)
    code, err = _sweep(capsys, out, "--chunk-size", "1")  # released: it resumes (all there)
    assert code == 0, err


def test_duplicate_chunks_with_identical_rows_are_repaired(capsys, finished, tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    out = _copy(finished, tmp_path)
    (out / "runs.parquet").unlink()
    chunks = sorted((out / "chunks").glob("*.parquet"))
    both = pa.concat_tables([pq.read_table(p) for p in chunks])
    pq.write_table(both, out / "chunks" / "rsb-0000000-0000001.parquet")  # another chunking
    code, err = _sweep(capsys, out, "--chunk-size", "2")
    assert code == 0, err
    assert pq.read_table(out / "runs.parquet").num_rows == 2


def test_bad_manifest_is_one_line(capsys, finished, tmp_path):
    out = _copy(finished, tmp_path)
    (out / "campaign.json").write_text("{not json")
    code, err = _cli(capsys, "replay", out, "--run", "0")
    assert code == 2 and "campaign.json" in err, err
    (out / "campaign.json").write_bytes(b"\x00\xff" * 100)
    code, err = _sweep(capsys, out)
    assert code == 2 and "campaign.json" in err, err


def test_replay_refuses_a_bad_record_rate(capsys, finished, tmp_path):
    for rate in ("0", "7", "-5"):
        code, err = _cli(capsys, "replay", finished, "--run", "0", "--record-rate", rate,
                         "--out", tmp_path / "r")
        assert code == 2 and "--record-rate" in err, err


def test_read_only_output_folder_is_exit_1_keeping_the_chunks(capsys, finished, tmp_path):
    import os
    import stat

    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    out = _copy(finished, tmp_path)
    (out / "runs.parquet").unlink()
    before = sorted(p.name for p in (out / "chunks").glob("*.parquet"))
    for p in (out, out / "chunks"):
        p.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        code, err = _sweep(capsys, out, "--runs", "3", "--chunk-size", "1")
    finally:
        for p in (out, out / "chunks"):
            p.chmod(stat.S_IRWXU)
    assert code == 1 and str(out) in err and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in (out / "chunks").glob("*.parquet")) == before


@pytest.mark.parametrize("code_,words", [("ENOSPC", "no space left"), ("EROFS", "cannot write"),
                                         ("EACCES", "cannot write")])
def test_write_failure_is_exit_1_one_line_keeping_the_chunks(capsys, monkeypatch, finished,
                                                             tmp_path, code_, words):
    import errno
    import os

    from blfquad.campaigns import runner

    out = _copy(finished, tmp_path)
    (out / "runs.parquet").unlink()
    before = sorted(p.name for p in (out / "chunks").glob("*.parquet"))

    def refuse(path, table):
        raise OSError(getattr(errno, code_), os.strerror(getattr(errno, code_)), str(path))

    monkeypatch.setattr(runner, "write_parquet", refuse)
    code, err = _sweep(capsys, out, "--runs", "3", "--chunk-size", "1")
    assert code == 1 and words in err and str(out) in err, err
    assert len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in (out / "chunks").glob("*.parquet")) == before


def test_ctrl_c_anywhere_in_main_is_exit_130_one_line(capsys, monkeypatch):
    from blfquad import cli

    def interrupted(only=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "build_parser", interrupted)
    code, err = _cli(capsys, "list")
    assert code == 130 and len(err.strip().splitlines()) == 1, err


@pytest.fixture
def terminal_sigint():
    """SIGINT handled by Python's own handler, as in a terminal (a background job's shell
    starts the tests ignoring it), for one test."""
    import signal

    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


def test_ctrl_c_that_a_library_wraps_in_its_own_error_is_still_exit_130(capsys, monkeypatch,
                                                                       terminal_sigint):
    """A library that catches the KeyboardInterrupt and raises an error of its own (pydantic
    building a schema while the command imports: a SchemaError) still ends the command as an
    interrupt; the same error without a Ctrl-C is not swallowed."""
    import os
    import signal

    from blfquad import cli

    def wrapped(only=None):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(10**6):  # the handler runs between two of these bytecodes
                pass
        except KeyboardInterrupt as e:
            raise RuntimeError("SchemaError: ... KeyboardInterrupt") from e

    monkeypatch.setattr(cli, "build_parser", wrapped)
    code, err = _cli(capsys, "list")
    assert code == 130 and err.strip().splitlines() == ["interrupted (Ctrl-C)"], err

    def fails(only=None):
        raise RuntimeError("a real error")

    monkeypatch.setattr(cli, "build_parser", fails)
    with pytest.raises(RuntimeError, match="a real error"):
        cli.main(["list"])
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # put back


def test_ctrl_c_while_writing_the_summary_is_exit_130(capsys, monkeypatch, finished, tmp_path):
    from blfquad.campaigns import summary

    out = _copy(finished, tmp_path)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(summary, "summarize", interrupted)
    code, err = _sweep(capsys, out, "--chunk-size", "1")
    assert code == 130 and "interrupted" in err and len(err.strip().splitlines()) == 1, err
    assert (out / "runs.parquet").is_file()


# --- the hang reproducers, in a subprocess with a generous time bound --------------------------
@pytest.mark.parametrize("kind", ["normal-nan", "fifo"])
def test_hang_reproducers_end_promptly(tmp_path, kind):
    import os
    import subprocess
    import sys
    from pathlib import Path

    import blfquad

    if kind == "fifo":
        fifo = tmp_path / "scen.toml"
        os.mkfifo(fifo)
        argv = ["sweep", str(_campaign_file(tmp_path, fifo))]
    else:
        argv = ["sweep", "pipe", "--runs", "2", "--vary", "start.dvx=normal:nan,1"]
    src = str(Path(blfquad.__file__).parents[1])
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run([sys.executable, "-m", "blfquad.cli", *argv, "--out",
                           str(tmp_path / "o")], capture_output=True, text=True, timeout=120,
                          env=env, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_nan_bounds_are_refused_not_reported_as_inside():
    import numpy as np

    from blfquad import GeometricController, HoverReference, QuadrotorPlant, simulate

    plant = QuadrotorPlant("pelican")
    x0 = plant.hover_state((0.0, 0.0, 1.0))
    nan = np.full(6, np.nan)
    with pytest.raises(ValueError, match="bounds must satisfy lower < 0 < upper"):
        simulate(plant, GeometricController(), HoverReference((0, 0, 1)), x0, 0.1,
                 bounds=(nan, nan))
    inf = np.full(6, np.inf)  # unmonitored is allowed
    res = simulate(plant, GeometricController(), HoverReference((0, 0, 1)), x0, 0.1,
                   bounds=(-inf, inf))
    assert res.outcome.ok


def test_a_read_only_installation_caches_compiled_code_in_a_user_folder(tmp_path, monkeypatch):
    from blfquad import _cache

    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(_cache.os, "access", lambda path, mode: False)  # root can write anywhere
    assert _cache.choose_cache_dir() == tmp_path / "blfquad" / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", "/somewhere")  # the user's own choice wins
    assert _cache.choose_cache_dir() is None
    monkeypatch.undo()
    assert _cache.choose_cache_dir(tmp_path) is None  # writable: Numba's default, beside it


@pytest.mark.parametrize("user_dir", [False, True])
def test_a_cache_compiled_against_another_layout_is_dropped(tmp_path, monkeypatch, user_dir):
    """Numba checks a cached function against its own file only; the layout's offsets it froze
    in are another file's: a changed ``layout.py`` must drop the cache (and only then)."""
    from numba.core.caching import UserProvidedCacheLocator

    from blfquad import _cache

    pkg = tmp_path / "pkg"
    (pkg / "models").mkdir(parents=True)
    (pkg / "layout.py").write_text("QP_N = 77\n")
    (pkg / "models" / "plant.py").write_text("")
    cache = tmp_path / "numba"
    if user_dir:
        monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
        py = pkg / "models" / "plant.py"
        assert _cache.cache_subpath(py) == UserProvidedCacheLocator.get_suitable_cache_subpath(
            str(py))
        folder = cache / _cache.cache_subpath(py)
    else:
        monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
        folder = pkg / "models" / "__pycache__"
    folder.mkdir(parents=True)
    files = [folder / "plant.deriv-10.py311.nbi", folder / "plant.deriv-10.py311.1.nbc"]
    other = folder / "unrelated.txt"
    for f in (*files, other):
        f.write_text("x")
    assert _cache.drop_stale(pkg) == 2  # no stamp yet: the cache may predate the stamps
    assert not any(f.exists() for f in files) and other.exists()
    for f in files:
        f.write_text("x")
    assert _cache.drop_stale(pkg) == 0 and all(f.exists() for f in files)  # same layout: kept
    (pkg / "layout.py").write_text("QP_N = 81\n")
    assert _cache.drop_stale(pkg) == 2 and not any(f.exists() for f in files)
    assert _cache.drop_stale(pkg) == 0


def test_ctrl_c_while_the_command_imports_its_modules_is_exit_130_one_line(tmp_path):
    """``import blfquad`` is light (the API loads on first use), so the heavy imports (Numba, the
    compiled modules) happen inside ``main``, which turns Ctrl-C into one line and exit 130."""
    import signal
    import subprocess
    import sys
    import time

    out = str(tmp_path / "out")
    # Ctrl-C as a terminal delivers it, also when these tests run as a background job (whose
    # shell starts them ignoring SIGINT, which Python and the command then leave ignored)
    code = ("import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "import sys, blfquad; assert 'numba' not in sys.modules; "
            f"from blfquad.cli import main; sys.exit(main(['run', 'pipe', '--out', {out!r}]))")
    proc = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    time.sleep(0.4)  # inside main: importing, compiling or flying, wherever it lands
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "interrupted (Ctrl-C)"
