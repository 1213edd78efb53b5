"""The ``blfquad`` command for the chapter-2 studies: files, tables, exit codes."""

import csv
import json

import pytest

from blfquad.cli import EXIT_BAD_INPUT, EXIT_OK, STUDIES, main


def test_help_lists_commands(capsys):
    assert main(["--help"]) == EXIT_OK
    out = capsys.readouterr().out
    assert "run" in out and "list" in out
    assert main(["run", "--help"]) == EXIT_OK
    out = capsys.readouterr().out
    assert "manipulator-sym" in out and "manipulator-asym" in out and "--duration" in out


def test_list_names_the_studies(capsys):
    assert main(["list"]) == EXIT_OK
    out = capsys.readouterr().out
    for name in STUDIES:
        assert name in out


def test_run_symmetric_writes_table_figure_and_files(tmp_path, capsys):
    out = tmp_path / "sym"
    assert main(["run", "manipulator-sym", "--out", str(out), "--duration", "0.5"]) == EXIT_OK
    printed = capsys.readouterr().out
    assert "BLF" in printed and "PID (matched)" in printed and "RMS [rad]" in printed
    for name in ("errors.csv", "errors.json", "errors.png"):
        assert (out / name).stat().st_size > 0
    assert (out / "errors.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = list(csv.DictReader((out / "errors.csv").open()))
    assert [(r["controller"], r["joint"]) for r in rows] == [
        ("BLF", "q1"), ("BLF", "q2"), ("PID (matched)", "q1"), ("PID (matched)", "q2")]
    assert all(float(r["upper"]) == 0.06 and float(r["lower"]) == -0.06 for r in rows)
    data = json.loads((out / "errors.json").read_text())
    assert data["duration_s"] == 0.5
    assert data["initial_error"]["z1dot_rad_s"] == [-1.0, -1.0]
    blf = data["runs"][0]
    assert blf["label"] == "BLF" and blf["stayed_inside"] is True
    assert not any(p.name.endswith(".tmp") for p in out.iterdir())  # atomic writes left nothing


def test_run_asymmetric_includes_the_gain_study(tmp_path):
    out = tmp_path / "asym"
    assert main(["run", "manipulator-asym", "--out", str(out), "--duration", "0.5"]) == EXIT_OK
    for name in ("errors.csv", "errors.json", "errors.png",
                 "gain_study.csv", "gain_study.json", "gain_study.png"):
        assert (out / name).stat().st_size > 0
    rows = list(csv.DictReader((out / "gain_study.csv").open()))
    assert len(rows) == 4 * 2 * 2  # 4 gain pairs x (BLF, PID) x 2 joints
    assert {float(r["lower"]) for r in rows} == {-0.06}
    assert {float(r["upper"]) for r in rows} == {0.1}


@pytest.mark.parametrize("argv", [
    ["run", "manipulator-sym", "--duration", "-1"],
    ["run", "manipulator-sym", "--duration", "abc"],
    ["run", "manipulator-sym", "--duration", "0.0005"],  # not a whole number of 1 ms steps
    ["run", "no-such-study"],
    ["run"],
    ["fly", "manipulator-sym"],
    [],
])
def test_bad_input_exits_2_with_a_clean_message(argv, capsys, tmp_path):
    if argv[:1] == ["run"] and len(argv) > 1:
        argv = argv + ["--out", str(tmp_path / "o")]
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if argv:
        assert "error" in err


def test_out_that_is_a_file_is_bad_input(tmp_path, capsys):
    f = tmp_path / "file.txt"
    f.write_text("x")
    assert main(["run", "manipulator-sym", "--out", str(f), "--duration", "0.1"]) == EXIT_BAD_INPUT
    assert "not a folder" in capsys.readouterr().err


def test_version_names_the_package(capsys):
    from blfquad import __version__
    from blfquad.cli import main

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"blfquad {__version__}"
