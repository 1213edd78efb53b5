"""mkdocs hook: the examples gallery, executed at build time.

For every ``examples/*.py`` a page ``examples/<name>.md`` is generated with the script's
docstring, its source and — for the scripts of :data:`EXECUTED` — what it printed and the
figures it wrote, run at build time in a fresh folder (``python examples/<name>.py ARGS`` with
``PYTHONPATH`` the worktree's ``src``).  The others say why they are not run (:data:`NOT_RUN`:
an extra, a firmware tree, minutes of flying).  An example in neither list, or an executed one
that fails or times out, is a warning, so ``mkdocs build --strict`` stops on it.

``BLFQUAD_GALLERY=0 mkdocs build`` skips the execution (the pages show the source only, and say
so).
"""

from __future__ import annotations

import ast
import logging
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mkdocs.structure.files import File

log = logging.getLogger("mkdocs.hooks.gallery")

ROOT = Path(__file__).resolve().parents[2]
EXAMPLES = ROOT / "examples"
#: scripts run at build time, with their arguments (kept short: the build stays in minutes)
EXECUTED = {
    "first_flight.py": ["--duration", "6", "--out", "figures"],
    "gym_blf_vs_random.py": ["--vehicles", "4", "--duration", "2"],
    "adaptive_missions.py": ["--scenario", "pipe", "--reading", "thesis"],
    "allocation_start_offsets.py": [],
    "funnel_demo.py": [],
    "ch3_sensitivity.py": ["table", "--mass", "1.33"],
    "inner_loop_study.py": [],
}
#: why the other scripts are not run at build time
NOT_RUN = {
    "comparison_rate_probe.py": "about 2 minutes of campaign flights on one core",
    "crazyflie_firmware_step_times.py": "needs the Crazyflie firmware tree (CRAZYFLIE_FIRMWARE)",
    "rotorpy_fly_blf.py": "needs the rotorpy extra (pip install 'blfquad[rotorpy]')",
    "thrust_limit_feasibility.py": "reads the results of a thrust-limit campaign "
                                   "(blfquad sweep thrust_limit)",
}
TIMEOUT = 900  # s per executed example


def _fence(text: str, lang: str = "") -> str:
    ticks = "````" if "```" in text else "```"
    return f"{ticks}{lang}\n{text.rstrip()}\n{ticks}\n"


def _run(script: Path, args: list[str], folder: Path) -> tuple[str, float]:
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src"), MPLBACKEND="Agg", COLUMNS="88")
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, str(script), *args], cwd=folder, env=env,
                          capture_output=True, text=True, timeout=TIMEOUT)
    took = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"exit {done.returncode}: {done.stderr.strip()[-800:]}")
    return done.stdout, took


def _page(script: Path, config, files) -> str:
    name = script.name
    doc = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8"))) or ""
    title, _, rest = doc.partition("\n")
    md = [f"# {name}\n", f"{title}\n", _fence(rest.strip()) if rest.strip() else ""]
    args = EXECUTED.get(name)
    if args is None:
        why = NOT_RUN.get(name)
        if why is None:
            log.warning(f"gallery: {name} is in neither EXECUTED nor NOT_RUN of "
                        f"docs/hooks/gallery.py")
            why = "not listed in the gallery"
        md.append(f"*Not executed at build time: {why}.*\n")
    elif os.environ.get("BLFQUAD_GALLERY", "1") == "0":
        md.append("*Not executed in this build (BLFQUAD_GALLERY=0).*\n")
    else:
        with tempfile.TemporaryDirectory(prefix="blfquad-gallery-") as tmp:
            try:
                out, took = _run(script, args, Path(tmp))
            except (RuntimeError, subprocess.TimeoutExpired) as err:
                log.warning(f"gallery: {name} failed at build time: {err}")
                out, took = f"(failed: {err})", float("nan")
            cmd = " ".join(["python", f"examples/{name}", *args])
            md.append(f"## Output\n\n`{cmd}`, run when these docs were built ({took:.0f} s):\n")
            md.append(_fence(out or "(no output)", "text"))
            for png in sorted(Path(tmp).rglob("*.png")):
                uri = f"examples/{script.stem}/{png.name}"
                files.append(File.generated(config, uri, content=png.read_bytes()))
                md.append(f"![{png.name}]({script.stem}/{png.name})\n")
    md.append("## Source\n")
    md.append(_fence(script.read_text(encoding="utf-8"), "python"))
    return "\n".join(md)


def on_files(files, config):
    scripts = sorted(EXAMPLES.glob("*.py"))
    index = ["# Examples\n",
             "Each script of `examples/` as a page: what it does, its source and, for the ones "
             "marked *executed*, what it printed and the figures it wrote when these docs were "
             "built.\n"]
    for script in scripts:
        page = _page(script, config, files)
        files.append(File.generated(config, f"examples/{script.stem}.md", content=page))
        doc = ast.get_docstring(ast.parse(script.read_text(encoding="utf-8"))) or ""
        mark = " (executed)" if script.name in EXECUTED else ""
        index.append(f"* [{script.name}]({script.stem}.md){mark}: {doc.partition(chr(10))[0]}")
    files.append(File.generated(config, "examples/index.md", content="\n".join(index) + "\n"))
    return files
