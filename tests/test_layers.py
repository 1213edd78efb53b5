"""The house's layering (docs/architecture.md): no module imports from a layer above its own,
no two modules import each other in a circle, and no module takes another's private names."""

from __future__ import annotations

import ast
from pathlib import Path

import blfquad

ROOT = Path(blfquad.__file__).parent

#: Layers, lowest first; a module may import from its own layer or below.
LAYERS = [
    {"layout", "constants", "rotations", "config", "atomic", "_cache", "_lazy", "background",
     "progress"},
    {"models", "references", "sensors", "estimation", "sim"},
    {"controllers"},
    {"scenarios"},
    {"analysis"},
    {"studies"},
    {"campaigns", "adapters", "envs"},
    {"report"},  # renders what it is given; flies nothing
    {"thesis"},  # the reproduction: readings' studies, claims, maps, chapter studies
    {"cli", "__main__"},
]
LAYER = {name: i for i, names in enumerate(LAYERS) for name in names}


def _module(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    return ".".join(("blfquad",) + rel.parts).removesuffix(".__init__")


def _imports(path: Path):
    """(imported module, names taken) of every import in ``path``, resolved to absolute names."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    pkg = _module(path).split(".")
    if path.name != "__init__.py":
        pkg = pkg[:-1]
    typing_only = {id(n) for b in ast.walk(tree) if isinstance(b, ast.If)
                   and getattr(b.test, "id", "") == "TYPE_CHECKING" for n in ast.walk(b)}
    for node in ast.walk(tree):
        if id(node) in typing_only:  # annotations only: no import at run time
            continue
        if isinstance(node, ast.ImportFrom):
            base = pkg[: len(pkg) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else []))
            yield mod, [a.name for a in node.names]
        elif isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, []


def _edges():
    for path in sorted(ROOT.rglob("*.py")):
        src = _module(path)
        for mod, names in _imports(path):
            if mod.startswith("blfquad"):
                yield src, mod, names


def _top(mod: str) -> str | None:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_package_has_a_layer():
    tops = {_top(_module(p)) for p in ROOT.rglob("*.py")} - {None}
    assert tops <= set(LAYER), f"modules without a declared layer: {sorted(tops - set(LAYER))}"


def test_no_import_runs_up_the_layers():
    up = [(src, mod) for src, mod, _ in _edges()
          if _top(src) and _top(mod) and LAYER[_top(mod)] > LAYER[_top(src)]]
    assert not up, ("imports that run back up the layers:\n"
                    + "\n".join(f"{a} -> {b}" for a, b in up))


def test_no_private_name_crosses_a_module():
    bad = [(src, mod, n) for src, mod, names in _edges() for n in names
           if n.startswith("_") and not n.startswith("__") and mod != src]
    assert not bad, "private names imported across modules:\n" + "\n".join(
        f"{a} takes {n} from {b}" for a, b, n in bad)


def test_no_import_circle_between_modules():
    graph: dict[str, set[str]] = {}
    modules = {_module(p) for p in ROOT.rglob("*.py")}
    for src, mod, names in _edges():
        targets = {f"{mod}.{n}" for n in names if f"{mod}.{n}" in modules} or {mod}
        graph.setdefault(src, set()).update(t for t in targets if t in modules and t != src
                                            and not t == "blfquad")
    seen: dict[str, int] = {}
    stack: list[str] = []

    def visit(node):  # depth-first search; state 1 = on the stack, 2 = done
        seen[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if seen.get(nxt) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(nxt):]
                                                                     + [nxt]))
            if nxt not in seen:
                visit(nxt)
        stack.pop()
        seen[node] = 2

    for node in sorted(graph):
        if node not in seen and not node.endswith("__init__"):
            visit(node)


def test_docs_table():
    """docs/architecture.md's floor table lists LAYERS, top floor first, package for package."""
    import re

    doc = (Path(__file__).parents[1] / "docs" / "architecture.md").read_text(encoding="utf-8")
    rows = [line for line in doc.splitlines() if re.match(r"\| \d+ \|", line)]
    drawn = [(int(r.split("|")[1]), set(re.findall(r"`([\w]+)`", r.split("|")[2]))) for r in rows]
    declared = [(i, set(names)) for i, names in reversed(list(enumerate(LAYERS)))]
    assert drawn == declared, (f"docs/architecture.md's floor table {drawn} does not match "
                               f"tests/test_layers.py's LAYERS {declared}")
