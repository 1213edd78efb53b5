"""The examples run to their end and print what their docstrings and docs say.

An example is the first code a newcomer copies; these run every one as a user would (a fresh
interpreter, its own working folder), on short horizons or few runs where it takes them.
Three had gone stale without any test noticing (``adaptive_missions.py``, ``ch3_sensitivity.py``
and ``crazyflie_firmware_step_times.py`` called APIs that no longer exist). The documentation's
gallery runs the quick ones too (``docs/hooks/gallery.py``). The standalone Python blocks of
the README and the docs run here as scripts too (``docs/architecture.md``'s lacked its
``njit`` import). Run them with ``pytest -m slow tests/test_examples.py``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
pytestmark = pytest.mark.slow  # about two minutes of fresh interpreters: CI's slow run


def run_example(name: str, *args: str, cwd: Path) -> str:
    """Run ``examples/name`` with ``args`` in ``cwd``; its standard output (fails on exit != 0).

    It keeps results as a first run would, in an empty folder of its own (the suite's
    ``BLFQUAD_RESULT_CACHE=0`` made the rate probe design one mission 30 times: 50 s, not 10)."""
    env = dict(os.environ, BLFQUAD_RESULT_CACHE=str(cwd / "kept"))
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{name} {' '.join(args)}:\n{proc.stderr[-3000:]}"
    return proc.stdout


def test_first_flight_writes_its_figures(tmp_path):
    out = run_example("first_flight.py", "--duration", "1", "--out", "figs", cwd=tmp_path)
    assert "rsb" in out and "smc" in out
    for png in ("position_errors.png", "attitude_errors.png", "path3d.png"):
        assert (tmp_path / "figs" / png).stat().st_size > 0


def test_adaptive_missions_reproduces_the_thesis_rows_of_docs_adaptive(tmp_path):
    out = run_example("adaptive_missions.py", "--scenario", "pipe", "--reading", "thesis",
                      cwd=tmp_path)
    rows = {line.split("|")[1].strip(): line.split("|")[2:5] for line in out.splitlines()
            if line.startswith("| ") and "---" not in line and "controller" not in line}
    # docs/adaptive.md, "Measured on the missions", pipe, thesis reading
    assert [c.strip() for c in rows["rsb"]] == ["bound violated", "0.072 of 64", "1.006 (theta)"]
    assert rows["blf-nominal (rho = 0)"][0].strip() == "completed"
    assert len(rows) == 4


def test_adaptive_missions_takes_every_reading(tmp_path):
    for key in ("designed", "best"):
        out = run_example("adaptive_missions.py", "--scenario", "pipe", "--reading", key,
                          cwd=tmp_path)
        assert out.startswith(f"pipe, {key} reading")
        assert sum(line.startswith("| rsb") for line in out.splitlines()) == 3


def test_gym_example_compares_the_law_with_random_actions(tmp_path):
    out = run_example("gym_blf_vs_random.py", "--vehicles", "2", "--duration", "1", cwd=tmp_path)
    assert "blf-nominal" in out and "random" in out


@pytest.mark.parametrize(("name", "says"), [("funnel_demo.py", "rsb-funnel completed"),
                                            ("allocation_start_offsets.py", "attitude-priority")])
def test_example_without_options_runs(tmp_path, name, says):
    assert says in run_example(name, cwd=tmp_path)


def test_rotorpy_example_flies_in_rotorpy(tmp_path):
    pytest.importorskip("rotorpy")
    out = run_example("rotorpy_fly_blf.py", "--duration", "1", cwd=tmp_path)
    assert "RMS position error" in out


def test_hover_linearisation_gives_the_critical_gain_of_docs_chapter3_findings(tmp_path):
    out = run_example("ch3_sensitivity.py", "linear", cwd=tmp_path)
    rows = [[c.strip() for c in line.split("|")[1:-1]] for line in out.splitlines()]
    thesis = {r[1]: float(r[3]) for r in rows if r[0] == "thesis values"}
    # docs/chapter3_findings.md, "Hover linearisation": G_crit (1/s) by motor time constant,
    # to the bisection's 0.5 % step (another processor's eigenvalues may move it by one step)
    assert thesis.keys() == {"1", "12.5", "20", "25"}
    assert [thesis[k] for k in ("1", "12.5", "20", "25")] == pytest.approx(
        [83.7, 47.9, 33.4, 26.3], rel=0.011)


def test_inner_loop_study_flies_both_inner_loops(tmp_path):
    out = run_example("inner_loop_study.py", "pipe", cwd=tmp_path)
    assert "| printed | completed" in out and "| consistent | completed" in out


def test_comparison_rate_probe_counts_its_runs(tmp_path):
    out = run_example("comparison_rate_probe.py", "--runs", "2", cwd=tmp_path)
    assert "completed" in out and "/2" in out


def test_crazyflie_example_times_the_firmware_controllers(tmp_path):
    if not os.environ.get("CRAZYFLIE_FIRMWARE"):
        pytest.skip("CRAZYFLIE_FIRMWARE is not set: no firmware tree to build the bindings from")
    out = run_example("crazyflie_firmware_step_times.py", cwd=tmp_path)
    assert "cf-lee" in out and "motor path" in out


def test_thrust_limit_example_reads_a_thrust_limit_campaign(tmp_path):
    sweep = subprocess.run([sys.executable, "-m", "blfquad", "sweep", "thrust_limit", "--runs",
                            "4", "--duration", "3", "--out", "tl", "--no-progress"], cwd=tmp_path,
                           env=dict(os.environ, BLFQUAD_RESULT_CACHE=str(tmp_path / "kept")),
                           capture_output=True, text=True, timeout=600)
    assert sweep.returncode == 0, sweep.stderr[-3000:]
    out = run_example("thrust_limit_feasibility.py", "tl", cwd=tmp_path)
    assert "check feasible" in out and "rsb" in out


#: the pages whose ```python blocks each run alone (docs/controllers.md's build on each other:
#: tests/test_controller_template.py runs them as one)
SNIPPET_PAGES = ("README.md", "docs/getting_started.md", "docs/architecture.md", "docs/rotorpy.md")
SNIPPETS = [(page, i) for page in SNIPPET_PAGES
            for i, _ in enumerate(re.findall(r"```python\n(.*?)```",
                                             (ROOT / page).read_text("utf-8"), re.S))]


@pytest.mark.parametrize(("page", "index"), SNIPPETS)
def test_a_python_snippet_of_the_docs_runs(tmp_path, page, index):
    code = re.findall(r"```python\n(.*?)```", (ROOT / page).read_text("utf-8"), re.S)[index]
    if "rotorpy" in code:
        pytest.importorskip("rotorpy")
    script = tmp_path / "snippet.py"
    script.write_text(code, encoding="utf-8")
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=600,
                          env=dict(os.environ, BLFQUAD_RESULT_CACHE=str(tmp_path / "kept")))
    assert proc.returncode == 0, f"{page}, python block {index + 1}:\n{proc.stderr[-3000:]}"
