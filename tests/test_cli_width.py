"""Everything the CLI prints fits ``COLUMNS`` (issue #28, item 4): ``list``, every command's
``--help`` (argparse's layout and the descriptions written line by line), the feasibility
tables and ``design``'s lines, each run in-process at 80 columns."""

from __future__ import annotations

import re
import unicodedata

import pytest

from blfquad.cli import build_parser, main

ANSI = re.compile(r"\x1b\[[0-9;]*m")
COMMANDS = sorted(build_parser()._subparsers._group_actions[0].choices)  # noqa: SLF001


def columns(line: str) -> int:
    """Terminal columns of ``line``: no colour codes, combining marks (the bar of m̄) take
    none."""
    return sum(not unicodedata.combining(ch) for ch in ANSI.sub("", line))


def _printed(argv, capsys, monkeypatch, width=80):
    monkeypatch.setenv("COLUMNS", str(width))
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out + out.err


def test_every_command_is_checked():
    assert {"run", "list", "feasibility", "design", "sweep", "replay", "reproduce",
            "crazyflie-app"} <= set(COMMANDS)


@pytest.mark.parametrize("argv", [["--help"], ["list"]] + [[c, "--help"] for c in COMMANDS
                                                           if c != "list"])
@pytest.mark.parametrize("width", [80, 60])
def test_help_and_list_fit_the_terminal(argv, width, capsys, monkeypatch):
    code, text = _printed(argv, capsys, monkeypatch, width)
    assert code == 0 and text.strip()
    wide = [ln for ln in text.splitlines() if columns(ln) > width]
    assert not wide, wide


def test_a_wrapped_study_line_continues_under_its_description(capsys, monkeypatch):
    """``run --help`` lists the studies as ``  name   description``: a description longer
    than the terminal continues in the description's column, not at the margin."""
    from blfquad.cli import STUDIES

    _, text = _printed(["run", "--help"], capsys, monkeypatch)
    lines = text.splitlines()
    for name in STUDIES:
        i = next(k for k, ln in enumerate(lines) if ln.startswith(f"  {name} "))
        column = len(lines[i]) - len(lines[i][2 + len(name):].lstrip())
        assert columns(lines[i]) > 60  # long enough that it had to wrap at 80
        assert lines[i + 1][:column].strip() == "" and lines[i + 1][column] != " ", lines[i + 1]


def test_feasibility_tables_fit_80_columns_and_name_what_they_leave_out(capsys, monkeypatch):
    code, text = _printed(["feasibility", "pipe", "--controllers", "rsb", "--set",
                           "duration=8"], capsys, monkeypatch)
    assert code == 0
    wide = [ln for ln in text.splitlines() if columns(ln) > 80]
    assert not wide, wide
    assert "feasible fraction" in text and "what the vehicle needs" in text
    if "(not shown here:" in text:  # what is left out is named, and where it is kept
        assert "--json" in text


def test_design_fits_80_columns(capsys, monkeypatch):
    code, text = _printed(["design", "pipe"], capsys, monkeypatch)
    assert code == 0
    wide = [ln for ln in text.splitlines() if columns(ln) > 80]
    assert not wide, wide
