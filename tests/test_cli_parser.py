"""The command line builds only the options of the command it runs: the same help and options
as the full parser, and ``blfquad --help`` imports none of the laws, the engine or matplotlib."""

from __future__ import annotations

import subprocess
import sys

from blfquad.cli import build_parser


def _commands(parser):
    action = parser._subparsers._group_actions[0]  # noqa: SLF001
    return action.choices, [(a.dest, a.help) for a in action._choices_actions]  # noqa: SLF001


def test_a_command_alone_gets_the_options_and_help_of_the_full_parser():
    full, listed = _commands(build_parser())
    none, listed_none = _commands(build_parser(None))
    assert listed_none == listed and list(none) == list(full)  # the same names, order and help
    assert all(not p._actions[1:] for p in none.values())  # noqa: SLF001  (-h only)
    for name, parser in full.items():
        alone, _ = _commands(build_parser(name))
        assert alone[name].format_help() == parser.format_help(), name
        others = [p for n, p in alone.items() if n != name]
        assert all(not p._actions[1:] for p in others), name  # noqa: SLF001
        assert ([a.dest for a in alone[name]._actions]  # noqa: SLF001
                == [a.dest for a in parser._actions]), name  # noqa: SLF001
        assert alone[name].get_default("func") is parser.get_default("func"), name


def test_the_top_level_help_imports_no_law_engine_or_figure_library():
    code = ("import sys\nfrom blfquad.cli import main\ntry:\n    main(['--help'])\n"
            "except SystemExit:\n    pass\n"
            "print(sorted(m for m in ('numba', 'scipy', 'matplotlib', 'blfquad.controllers.robust',"
            " 'blfquad.thesis.reproduction', 'blfquad.studies') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "run" in out.stdout and "reproduce" in out.stdout  # the help itself
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout
