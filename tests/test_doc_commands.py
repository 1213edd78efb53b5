"""Every ``blfquad`` command the README and the docs show is one the command line accepts, and
every dotted name they cite (``sim.engine.run_loop``, ``blfquad.studies.readings.reading``)
exists, as does every fully named cross-reference of the package's docstrings
(``:func:`~blfquad.sim.simulate.simulate_many```).

The commands are read from fenced code blocks and inline code spans of ``README.md`` and
``docs/**/*.md`` and parsed by :func:`blfquad.cli.build_parser` (nothing is run), so a renamed
option or command that a page still shows fails here.  Not checked: a span that only names a
command or an option in prose (no argument after the command, or ending with an option),
templates (``MISSION``, ``DIR``, ``...``, ``[...]``, ``<...>``) and Python's ``from blfquad
import``.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import re
import shlex
from pathlib import Path

import pytest

from blfquad.cli import BadInput, build_parser

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
_TEMPLATE = re.compile(r"\.\.\.|[\[<]|\b[A-Z][A-Z_]{2,}\b(?!=)")


def shown_commands(text: str) -> list[str]:
    """The ``blfquad ...`` command lines of a Markdown page (module docstring)."""
    found = []
    for block in re.findall(r"```[a-z]*\n(.*?)```", text, re.S):
        for line in block.splitlines():
            m = re.match(r"(?:.*&&\s*|\s*\$?\s*)(?:[A-Z_]+=\S+ )*(blfquad [^#|;&]*)", line)
            if m:
                found.append(m.group(1).strip())
    for span in re.findall(r"`(blfquad [^`]+)`", text):
        words = span.split()
        if len(words) > 2 and not words[-1].startswith("-"):
            found.append(span.strip())
    return [c for c in found if not c.startswith("blfquad import") and not _TEMPLATE.search(c)]


def _cases():
    seen: dict[str, str] = {}
    for page in PAGES:
        for cmd in shown_commands(page.read_text(encoding="utf-8")):
            seen.setdefault(cmd, str(page.relative_to(ROOT)))
    return sorted((page, cmd) for cmd, page in seen.items())


CASES = _cases()


def test_the_pages_show_commands():
    # the extraction itself: the README's set-up command (after `&&`) and a sweep are found, a
    # span naming an option in prose is not
    commands = {cmd for _, cmd in CASES}
    assert "blfquad reproduce" in commands
    assert any(c.startswith("blfquad sweep pipe --runs") for c in commands)
    assert "blfquad run --set" not in commands
    assert len(CASES) > 40


@pytest.mark.parametrize(("page", "command"), CASES)
def test_a_shown_command_parses(page, command):
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            build_parser().parse_args(shlex.split(command)[1:])
    except SystemExit as stop:
        assert not stop.code, f"{page}: `{command}`: {err.getvalue().strip()}"
    except BadInput as bad:
        pytest.fail(f"{page}: `{command}`: {bad}")


def test_a_wrong_option_is_caught():
    (bad,) = shown_commands("```bash\nblfquad run pipe --no-such-option 3\n```\n")
    with pytest.raises((SystemExit, BadInput)), contextlib.redirect_stderr(io.StringIO()):
        build_parser().parse_args(shlex.split(bad)[1:])


_PACKAGES = "|".join(sorted(p.stem if p.is_file() else p.name
                            for p in (ROOT / "src" / "blfquad").iterdir()
                            if (p.suffix == ".py" or (p / "__init__.py").exists())
                            and not p.name.startswith("__")))
_CITED = re.compile(rf"`((?:blfquad\.)?(?:{_PACKAGES})(?:\.[A-Za-z_]\w*)+)")


def _resolves(dotted: str) -> bool:
    parts = (dotted if dotted.startswith("blfquad.") else "blfquad." + dotted).split(".")
    for i in range(len(parts), 0, -1):  # the longest importable module, then attributes
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            if not hasattr(obj, name):
                return False
            obj = getattr(obj, name)
        return True
    return False


CITED = sorted({(m, str(page.relative_to(ROOT))) for page in PAGES
                for m in _CITED.findall(page.read_text(encoding="utf-8"))
                if not m.endswith((".py", ".toml", ".json", ".md"))})


def test_the_pages_cite_names():
    assert len(CITED) > 100 and ("sim.engine.run_loop", "docs/compile_time.md") in CITED


@pytest.mark.parametrize(("name", "page"), CITED)
def test_a_cited_name_exists(name, page):
    assert _resolves(name), f"{page} cites `{name}`, which blfquad does not have"


def test_a_gone_name_is_caught():
    assert not _resolves("studies.readings.best_chance")  # gone since the design rule


DOCSTRING_REFS = sorted({(m, str(f.relative_to(ROOT)))
                         for f in (ROOT / "src" / "blfquad").rglob("*.py")
                         for m in re.findall(r":(?:func|class|data|meth|attr|mod|obj|exc):`~?"
                                             r"(blfquad\.[\w.]+)`", f.read_text("utf-8"))})


@pytest.mark.parametrize(("name", "source"), DOCSTRING_REFS)
def test_a_docstring_reference_exists(name, source):
    assert _resolves(name), f"{source} refers to `{name}`, which blfquad does not have"
