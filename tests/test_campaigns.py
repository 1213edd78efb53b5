"""Monte Carlo campaigns: validation before flying, seeds, resume after SIGKILL, dead workers,
a real Dask LocalCluster, the summary's Wilson intervals, the CLI and replay.

Every campaign here flies a 10 s hover-move-drop mission (a payload picked up and dropped on a
target, a gust, the ground), so a flight takes ~10 ms.  The tests that fly the 120-flight
reference campaign on worker processes, kill workers or processes, or start a Dask cluster take
seconds each and are marked ``slow`` (the default run deselects them, ``-m slow`` runs them);
the rest run in a few seconds.  Nothing here measures wall-clock time.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from blfquad.campaigns.cli import main
from blfquad.campaigns.flight import Flyer
from blfquad.campaigns.runner import (
    CHUNKS,
    TABLE,
    InProcessExecutor,
    LocalExecutor,
    plan_tasks,
    read_results,
    run_campaign,
)
from blfquad.campaigns.spec import load_campaign, parameter_rng, run_seed
from blfquad.campaigns.summary import summarize, wilson_interval
from blfquad.config import ConfigError

SCENARIO = """
name = "hover-drop"
description = "test mission: hover, move 1 m with a payload, drop it on a target"
duration = 10.0
vehicle = "pelican"
controllers = ["rsb", "geometric"]
[rates]
physics = 1000
control = 500
record = 50
[bounds]
position = [0.3, 0.3, 0.16]
attitude = [0.5, 0.5, 0.25]
[start]
position = [0.0, 0.0, 1.5]
[wind]
mean = [1.0, 0.0, 0.0]
gusts = [{ start = 3.0, duration = 1.0, velocity = [0.0, 1.0, 0.0] }]
[[obstacles]]
type = "ground"
name = "ground"
z = 0.0
[[payloads]]
name = "B1"
mass = 0.3
com = [0.01, 0.0, -0.06]
inertia = [3e-4, 3e-4, 3e-4]
pick_time = 1.0
drop_time = 7.0
target = [1.0, 0.0, 0.0]
target_radius = 0.2
[[waypoints]]
t = 0.0
position = [0.0, 0.0, 1.5]
stop = true
[[waypoints]]
t = 1.5
position = [0.0, 0.0, 1.5]
stop = true
[[waypoints]]
t = 5.0
position = [1.0, 0.0, 1.5]
stop = true
[[waypoints]]
t = 10.0
position = [1.0, 0.0, 1.5]
stop = true
"""

CAMPAIGN = """
name = "test-campaign"
scenario = "hover_drop.toml"
runs = 60
seed = 20261214
controllers = ["rsb", "geometric"]
chunk_size = 5
record_rate = 10
sensor_rate = 500
[overrides]
gains = { rsb = { mass = 1.2 } }
[vary]
payload.mass_scale = { dist = "uniform", low = 0.5, high = 2.5 }
payload.B1.com_dx = { dist = "normal", mean = 0.0, std = 0.01, low = -0.02, high = 0.02 }
wind.speed = { dist = "uniform", low = 0.0, high = 4.0 }
wind.direction = { dist = "uniform", low = -3.14159, high = 3.14159 }
gust.start = { dist = "uniform", low = 2.0, high = 6.0 }
gust.speed = { dist = "choice", values = [0.0, 1.0, 3.0] }
start.dx = { dist = "uniform", low = -0.1, high = 0.1 }
start.dyaw = { dist = "uniform", low = -0.05, high = 0.05 }
sensor.std_position = { dist = "uniform", low = 0.0, high = 0.002 }
gains.geometric.position_gain = { dist = "uniform", low = 3.0, high = 5.0 }
"""


def write_campaign(folder: Path, text: str = CAMPAIGN, scenario: str = SCENARIO) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "hover_drop.toml").write_text(scenario, encoding="utf-8")
    path = folder / "campaign.toml"
    path.write_text(text, encoding="utf-8")
    return path


def assert_tables_identical(a: pa.Table, b: pa.Table) -> None:
    """Same schema, same rows in the same order, floats equal bit for bit (NaN included)."""
    assert a.schema == b.schema
    assert a.num_rows == b.num_rows
    for name in a.column_names:
        x, y = a.column(name), b.column(name)
        if pa.types.is_floating(x.type):
            xa = x.to_numpy().view(np.uint64)
            ya = y.to_numpy().view(np.uint64)
            assert np.array_equal(xa, ya), name
        else:
            assert x.to_pylist() == y.to_pylist(), name


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory) -> Path:
    return write_campaign(tmp_path_factory.mktemp("campaign"))


@pytest.fixture(scope="module")
def reference(campaign_file, tmp_path_factory):
    """The campaign flown once, uninterrupted, through the CLI: (out folder, table).

    Its 120 flights on worker processes, with the figures, take seconds: every test that uses
    it is marked ``slow``.
    """
    out = tmp_path_factory.mktemp("reference")
    code = main(["sweep", str(campaign_file), "--out", str(out), "--no-progress"])
    assert code == 0
    return out, pq.read_table(out / TABLE)


# --- statistics ---------------------------------------------------------------------------------
def test_wilson_interval_matches_hand_computed_and_published_values():
    # by hand, k = 5, n = 10, z = 1.959964: z² = 3.841459, 1 + z²/n = 1.3841459,
    # centre = (0.5 + 0.1920729) / 1.3841459 = 0.5,
    # half = 1.959964 / 1.3841459 * sqrt(0.025 + 3.841459 / 400) = 1.416007 * 0.1860205 = 0.2634063
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.5 - 0.2634063, abs=1e-6)
    assert hi == pytest.approx(0.5 + 0.2634063, abs=1e-6)
    # k = 0, n = 10: upper = (z²/2n + z sqrt(z²/4n²)) / (1 + z²/n) = (z²/n) / 1.3841459
    #                      = 0.2775328
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775328), abs=1e-6)
    # Newcombe (1998), Stat. Med. 17:857, table I, method 3 (Wilson score without continuity
    # correction), to the four decimals printed there
    for (k, n), (lo, hi) in {(81, 263): (0.2553, 0.3662), (15, 148): (0.0624, 0.1605),
                             (0, 20): (0.0, 0.1611), (1, 29): (0.0061, 0.1718)}.items():
        got = wilson_interval(k, n)
        assert got == pytest.approx((lo, hi), abs=5e-5), (k, n)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="k <= n"):
        wilson_interval(3, 2)
    with pytest.raises(ValueError, match="confidence"):
        wilson_interval(1, 2, confidence=1.5)


# --- the campaign file ----------------------------------------------------------------------------
BAD = [
    ('payload.colour = { dist = "uniform", low = 0, high = 1 }', "vary.payload.colour"),
    ('payload.B9.mass = { dist = "uniform", low = 0.1, high = 1 }', "B9"),
    ('payload.mass = { dist = "uniform", low = 1.0, high = 0.5 }', "vary.payload.mass"),
    ('payload.mass = { dist = "uniform", low = 0.0, high = 0.5 }', "vary.payload.mass"),
    ('payload.mass = { dist = "normal", mean = 0.3, std = 0.1 }', "vary.payload.mass"),
    ('wind.speed = { dist = "normal", mean = 1.0, std = -0.1 }', "vary.wind.speed"),
    ('wind.speed = { dist = "normal", mean = 0.0, std = 0.1, low = 5.0, high = 6.0 }',
     "vary.wind.speed"),
    ('wind.speed = { dist = "gamma", shape = 2.0 }', "vary.wind.speed"),
    ('start.dx = { dist = "uniform", low = -0.35, high = 0.1 }', "vary.start.dx"),
    ('start.dz = { dist = "normal", mean = 0.0, std = 0.01 }', "vary.start.dz"),
    ('start.droll = { dist = "uniform", low = -0.6, high = 0.0 }', "vary.start.droll"),
    ('gains.rsb.E_p = { dist = "uniform", low = 0.5, high = 1.2 }', "vary.gains.rsb.E_p"),
    ('gains.rsb.colour = { dist = "fixed", value = 1.0 }', "vary.gains.rsb.colour"),
    ('gains.pid9000.mass = { dist = "fixed", value = 1.0 }', "vary.gains.pid9000.mass"),
    ('sensor.std_rate = { dist = "uniform", low = -0.1, high = 0.1 }', "vary.sensor.std_rate"),
]


@pytest.mark.parametrize("line, field", BAD)
def test_a_bad_distribution_fails_before_any_run_naming_the_field(tmp_path, line, field):
    key = line.split("=")[0].strip()
    base = "\n".join(x for x in CAMPAIGN.splitlines() if x.split("=")[0].strip() != key)
    path = write_campaign(tmp_path, base + "\n" + line + "\n")
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert field in str(err.value)


@pytest.mark.parametrize("old, new, field", [
    ("runs = 60", "runs = -5", "runs"),
    ("runs = 60", "runs = 0", "runs"),
    ("chunk_size = 5", "chunk_size = -1", "chunk_size"),
    ("seed = 20261214", "seed = -1", "seed"),
    ("record_rate = 10", "record_rate = 300", "record_rate"),
    ('controllers = ["rsb", "geometric"]', 'controllers = ["rsb", "pid9000"]', "pid9000"),
    ("[overrides]", "colour = 3\n[overrides]", "colour"),
    ("gains = { rsb = { mass = 1.2 } }", "gains = { rsb = { E_p = 2.0 } }", "E_p"),
    ('scenario = "hover_drop.toml"', 'scenario = "nowhere.toml"', "scenario"),
])
def test_a_bad_campaign_field_fails_before_any_run_naming_it(tmp_path, old, new, field):
    assert old in CAMPAIGN
    path = write_campaign(tmp_path, CAMPAIGN.replace(old, new))
    with pytest.raises(ConfigError) as err:
        load_campaign(path)
    assert field in str(err.value)


def test_the_cli_reports_a_bad_file_in_one_line_with_code_2_and_flies_nothing(tmp_path, capsys):
    path = write_campaign(tmp_path, CAMPAIGN.replace("runs = 60", "runs = -5"))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "runs" in err[0]
    assert not out.exists()
    # on the command line too: a negative count and an impossible --vary
    path = write_campaign(tmp_path)
    assert main(["sweep", str(path), "--out", str(out), "--runs", "-3"]) == 2
    assert "runs" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out), "--vary", "wind.speed=uniform:3,1"]) == 2
    assert "wind.speed" in capsys.readouterr().err
    assert main(["sweep", str(path), "--out", str(out), "--vary", "wind.sped=1.0"]) == 2
    assert "wind.sped" in capsys.readouterr().err
    assert not out.exists()


def test_the_packaged_campaigns_load():
    for name in ("pipe", "ring"):
        c = load_campaign(name)
        assert c.spec.runs > 0 and c.spec.vary


# --- seeds and rows -------------------------------------------------------------------------------
def test_identical_seeds_give_bit_identical_rows_and_each_run_replays_alone(campaign_file):
    a = Flyer(load_campaign(campaign_file))
    b = Flyer(load_campaign(campaign_file))
    runs = [0, 1, 2, 3]
    for ctrl in ("rsb", "geometric"):
        ta, tb = a.fly_chunk(ctrl, runs), b.fly_chunk(ctrl, runs)
        assert_tables_identical(ta, tb)
        # run 2 on its own (another order, another flyer) gives the same row
        assert_tables_identical(b.fly_chunk(ctrl, [2]), ta.slice(2, 1))
    seeds = [run_seed(20261214, i) for i in range(4)]
    assert ta.column("seed").to_pylist() == seeds
    assert len(set(seeds)) == 4 and all(0 <= s < 2**63 for s in seeds)
    # another campaign seed: other runs
    other = Flyer(load_campaign(campaign_file, changes={"seed": 7}))
    assert other.fly_chunk("rsb", [0]).column("input.wind.speed")[0] != ta.column(
        "input.wind.speed")[0]


def test_a_chunk_flies_as_blocks_and_each_row_is_the_run_flown_alone(campaign_file,
                                                                     monkeypatch):
    """A chunk's runs (events: the payload's drop and a gust; mocap noise) fly together in the
    block kernel, and every row is the row of that run flown alone, bit for bit."""
    from blfquad.sim import engine as E
    from blfquad.sim.simulate import BLOCK_MIN_RUNS

    used = []
    blocks = E.compiled_blocks()
    monkeypatch.setattr(E, "compiled_blocks", lambda: used.append(1) or blocks)
    c = load_campaign(campaign_file)
    f = Flyer(c)
    runs = list(range(BLOCK_MIN_RUNS + 1))
    chunk = f.fly_chunk("rsb", runs)
    assert used  # the block kernel flew them
    alone = pa.Table.from_pylist([f.fly(r, c.seed_of(r), "rsb")[0] for r in runs],
                                 schema=f.schema)
    assert_tables_identical(chunk, alone)


def test_a_chunk_whose_joint_call_raises_flies_each_run_alone(campaign_file, monkeypatch):
    """An error raised in the chunk's one call (by any run) costs no other run its row: each
    run flies alone, and only a failing one gets an error row."""
    import blfquad.campaigns.flight as F

    f = Flyer(load_campaign(campaign_file))
    runs = [0, 1, 2]
    expected = f.fly_chunk("geometric", runs)
    many = F.simulate_many

    def fails_together(specs, **kw):
        if len(specs) > 1:
            raise ValueError("one run's set-up is wrong")
        if specs[0].seed == f.campaign.seed_of(1):
            raise ValueError("run 1 cannot fly")
        return many(specs, **kw)

    monkeypatch.setattr(F, "simulate_many", fails_together)
    t = f.fly_chunk("geometric", runs)
    outcomes = t.column("outcome").to_pylist()
    assert outcomes[1] == "error" and "error" not in outcomes[::2]
    assert "run 1 cannot fly" in t.column("message")[1].as_py()
    for i in (0, 2):
        assert_tables_identical(t.slice(i, 1), expected.slice(i, 1))


def test_a_parameter_keeps_its_values_when_other_parameters_are_added(campaign_file):
    c1 = load_campaign(campaign_file)
    c2 = load_campaign(campaign_file, vary={"start.dy": {"dist": "uniform", "low": -0.1,
                                                         "high": 0.1}})
    for i in range(5):
        s = run_seed(c1.spec.seed, i)
        v1, v2 = c1.sample(s), c2.sample(s)
        assert {k: v2[k] for k in v1} == v1
    g = parameter_rng(123, "wind.speed")
    assert g.uniform() == parameter_rng(123, "wind.speed").uniform()


def test_rows_hold_the_sampled_inputs_and_the_physics_they_imply(campaign_file):
    c = load_campaign(campaign_file)
    f = Flyer(c)
    t = f.fly_chunk("geometric", list(range(8)))
    scale = np.array(t.column("input.payload.mass_scale").to_pylist())
    assert np.allclose(t.column("payload_mass_max_kg").to_numpy(), 0.3 * scale)
    assert np.allclose(t.column("wind_speed_mps").to_numpy(),
                       t.column("input.wind.speed").to_numpy())
    for i in range(8):
        setup = f.setup(run_seed(c.spec.seed, i))
        e0 = setup.kwargs["x0"][:3] - c.mission.reference.evaluate(0.0)[:3]
        assert np.all(np.abs(e0) < np.asarray(c.mission.spec.bounds.position))
        (b1,) = setup.payloads
        assert b1.com[0] == pytest.approx(0.01 + setup.values["payload.B1.com_dx"])
        labels = [e.label for e in setup.kwargs["events"]]
        assert labels.count("gust on") == 1 and "drop B1" in labels
    assert set(t.column("outcome").to_pylist()) <= {"completed", "bound violated", "collided",
                                                   "diverged", "command not finite", "crashed"}


def test_an_unvaried_campaign_flies_exactly_the_single_run_mission(tmp_path):
    from blfquad.studies import fly_mission

    path = write_campaign(tmp_path, CAMPAIGN.split("[vary]")[0].replace("sensor_rate = 500\n", "")
                          .replace("record_rate = 10", "record_rate = 50"))
    c = load_campaign(path)
    row, res = Flyer(c).fly(0, run_seed(c.spec.seed, 0), "rsb")
    ref = fly_mission(c.mission, ["rsb"]).flights[0]
    assert np.array_equal(res.x, ref.result.x) and np.array_equal(res.e, ref.result.e)
    assert row["outcome"] == ref.result.outcome.kind.value
    landed = {d.target: d.miss_distance for d in ref.drops}  # none if the flight ended first
    assert row["miss_m.B1"] == landed["B1"] if "B1" in landed else np.isnan(row["miss_m.B1"])


# --- running, resuming, dying ---------------------------------------------------------------------
@pytest.mark.slow  # the reference campaign: 120 flights on worker processes
def test_the_reference_campaign_is_complete_sorted_and_summarised(reference):
    out, table = reference
    runs = table.column("run").to_pylist()
    ctrls = table.column("controller").to_pylist()
    assert list(zip(runs, ctrls)) == [(r, c) for r in range(60) for c in ("rsb", "geometric")]
    assert (out / "summary.json").is_file()
    for name in ("violation_vs_payload_mass", "violation_vs_wind_speed",
                 "peak_ratio_distribution"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 10_000
    s = summarize(table, ["rsb", "geometric"], worst_cases=3, replay_source=str(out))
    for ctrl, e in s["controllers"].items():
        assert e["flights"] == 60
        k = e["bound_violated"]["count"]
        assert k == sum(v for v, c in zip(table.column("bound_violated").to_pylist(), ctrls)
                        if c == ctrl)
        assert (e["bound_violated"]["low"], e["bound_violated"]["high"]) == wilson_interval(k, 60)
        ratios = [w["max_peak_ratio"] for w in e["worst"]]
        assert ratios == sorted(ratios, reverse=True) and len(ratios) == 3
        assert e["worst"][0]["replay"].startswith(f"blfquad replay {out} --seed ")


@pytest.mark.slow  # the reference campaign: 120 flights on worker processes
def test_rerunning_a_finished_campaign_flies_nothing_and_changes_nothing(
        campaign_file, reference, capsys):
    out, table = reference
    assert main(["sweep", str(campaign_file), "--out", str(out), "--no-progress",
                 "--no-figures"]) == 0
    assert "all 120 flights were already in" in capsys.readouterr().out
    assert_tables_identical(pq.read_table(out / TABLE), table)


def _sweep_until(campaign_file: Path, out: Path, n_chunks: int, sig: int, to_group: bool):
    """Run ``blfquad sweep`` in a new session; once ``n_chunks`` chunks exist, send ``sig``.

    Returns (exit code, stderr).  Whatever is left of the session afterwards is killed.
    """
    cmd = [sys.executable, "-m", "blfquad.campaigns.cli", "sweep", str(campaign_file),
           "--out", str(out), "--no-progress", "--no-figures", "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if len(list((out / CHUNKS).glob("*.parquet"))) >= n_chunks:
                break
            time.sleep(0.005)
        assert proc.poll() is None, proc.stderr.read().decode()
        if to_group:  # as a terminal's Ctrl-C does: the whole foreground group
            os.killpg(proc.pid, sig)
        else:
            os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=60)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)  # the session this test started (its worker)
        except ProcessLookupError:
            pass
    return proc.returncode, err.decode()


@pytest.mark.slow
def test_ctrl_c_then_sigkill_mid_campaign_then_rerun_gives_exactly_the_uninterrupted_table(
        campaign_file, reference, tmp_path):
    out = tmp_path / "killed"
    n_tasks = len(plan_tasks(load_campaign(campaign_file), set()))
    # Ctrl-C: a clean stop, exit code 130, what finished is kept
    code, err = _sweep_until(campaign_file, out, 2, signal.SIGINT, to_group=True)
    assert code == 130, err
    assert "interrupted: kept" in err and "rerun the same command to resume" in err
    n_after_int = len(list((out / CHUNKS).glob("*.parquet")))
    assert 2 <= n_after_int < n_tasks
    # then SIGKILL of the resumed campaign's process, mid-way
    code, err = _sweep_until(campaign_file, out, n_after_int + 3, signal.SIGKILL, to_group=False)
    assert code == -signal.SIGKILL
    kept = {p.name: p.read_bytes() for p in (out / CHUNKS).glob("*.parquet")}
    assert n_after_int + 3 <= len(kept) < n_tasks  # killed mid-way
    assert not (out / TABLE).exists()
    # a leftover temporary file of a killed writer is ignored and cleaned
    (out / CHUNKS / ".rsb-0000055-0000059.parquet.123.tmp").write_bytes(b"half a chunk")

    campaign = load_campaign(campaign_file)
    report = run_campaign(campaign, out, executor=LocalExecutor(2), progress=False)
    assert report.complete and not report.failures and not report.retries
    assert report.reused == sum(pq.read_metadata(out / CHUNKS / n).num_rows for n in kept)
    assert report.reused + report.flown == 120
    for name, data in kept.items():  # what finished before the kill was kept, not flown again
        assert (out / CHUNKS / name).read_bytes() == data
    assert not list((out / CHUNKS).glob(".*.tmp"))
    table = pq.read_table(out / TABLE)
    pairs = list(zip(table.column("run").to_pylist(), table.column("controller").to_pylist()))
    assert len(pairs) == len(set(pairs)) == 120  # each run once
    assert_tables_identical(table, reference[1])


@pytest.mark.slow
def test_a_dead_worker_is_retried_and_reported_and_a_task_that_keeps_dying_is_not_lost(
        campaign_file, reference, tmp_path):
    campaign = load_campaign(campaign_file)
    executor = LocalExecutor(2, retries=1)
    state = {"kills": 0, "retried": None}

    def on_event(ev):
        if ev.kind == "tick" and state["kills"] == 0:
            # the first task's worker is mid-task (4 of its 5 flights to go): kill it
            os.kill(executor.worker_pids[0], signal.SIGKILL)
            state["kills"] = 1
        elif ev.kind == "retry" and state["retried"] is None:
            state["retried"] = ev.task.key
        elif (ev.kind == "tick" and state["kills"] == 1 and ev.task.key == state["retried"]):
            # the retried task is running again: kill every worker, so it dies a second time
            for pid in executor.worker_pids:
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
            state["kills"] = 2

    out = tmp_path / "dying"
    report = run_campaign(campaign, out, executor=executor, progress=False, on_event=on_event)
    assert state["kills"] == 2
    assert report.retries and "SIGKILL" in report.retries[0]
    assert any(state["retried"].split("-")[0] in f and "gave up" in f for f in report.failures)
    assert report.missing > 0 and report.table is None and not (out / TABLE).exists()
    # the CLI says so with exit code 1; rerunning flies exactly the missing runs
    report2 = run_campaign(campaign, out, executor=InProcessExecutor(), progress=False)
    assert report2.complete and report2.flown == report.missing
    assert_tables_identical(report2.table, reference[1])


@pytest.mark.slow
def test_a_dask_local_cluster_gives_the_same_table(campaign_file, reference, tmp_path, capsys):
    distributed = pytest.importorskip(
        "distributed", reason="the 'distributed' package (extra blfquad[dask]) is not installed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        out = tmp_path / "dask"
        code = main(["sweep", str(campaign_file), "--out", str(out), "--no-progress",
                     "--no-figures", "--scheduler", address])
        assert code == 0, capsys.readouterr().err
    assert "Dask cluster at tcp://127.0.0.1" in capsys.readouterr().out
    assert_tables_identical(pq.read_table(out / TABLE), reference[1])


def test_an_unreachable_scheduler_is_a_failure_not_a_hang(campaign_file, tmp_path):
    pytest.importorskip("distributed", reason="the 'distributed' package is not installed")
    import socket

    from blfquad.campaigns.dask_runner import DaskExecutor
    from blfquad.campaigns.runner import CampaignError

    with socket.socket() as s:  # a loopback port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    executor = DaskExecutor(f"tcp://127.0.0.1:{port}", timeout=1.0)
    with pytest.raises(CampaignError, match="cannot connect"):
        run_campaign(load_campaign(campaign_file), tmp_path / "x", executor=executor,
                     progress=False)


@pytest.mark.slow  # the reference campaign: 120 flights on worker processes
def test_another_campaign_in_the_same_folder_is_refused(campaign_file, reference, capsys):
    out, _ = reference
    code = main(["sweep", str(campaign_file), "--out", str(out), "--seed", "5", "--no-progress"])
    assert code == 2
    assert "another campaign" in capsys.readouterr().err


@pytest.mark.slow  # the reference campaign: 120 flights on worker processes
def test_more_runs_reuse_the_finished_ones(campaign_file, reference, tmp_path):
    out = tmp_path / "grow"
    c = load_campaign(campaign_file, changes={"runs": 10, "controllers": ["rsb"]})
    first = run_campaign(c, out, executor=InProcessExecutor(), progress=False)
    assert first.complete and first.flown == 10
    bigger = load_campaign(campaign_file, changes={"runs": 15, "controllers": ["rsb"]})
    second = run_campaign(bigger, out, executor=InProcessExecutor(), progress=False)
    assert second.reused == 10 and second.flown == 5
    ref = reference[1]
    mask = pc.and_(pc.equal(ref.column("controller"), "rsb"), pc.less(ref.column("run"), 15))
    assert_tables_identical(second.table, ref.filter(mask))


# --- replay -------------------------------------------------------------------------------------
@pytest.mark.slow  # the reference campaign: 120 flights on worker processes
def test_replay_of_a_worst_case_matches_its_row(reference, capsys, tmp_path):
    out, table = reference
    s = summarize(table, ["rsb", "geometric"], worst_cases=1)
    worst = s["controllers"]["geometric"]["worst"][0]
    code = main(["replay", str(out), "--seed", str(worst["seed"]), "--controller", "geometric",
                 "--out", str(tmp_path / "replay")])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "matches the campaign's row" in text and f"run {worst['run']}" in text
    assert (tmp_path / "replay" / "geometric-position-errors.png").is_file()
    campaign, rows = read_results(out)
    assert rows.num_rows == table.num_rows
    assert main(["replay", str(out), "--run", "3", "--controller", "rsb",
                 "--out", str(tmp_path / "r2")]) == 0
    assert "matches" in capsys.readouterr().out
    assert main(["replay", str(out), "--seed", "1", "--run", "2"]) == 2


def test_wilson_limits_are_exact_at_zero_and_all():
    """0/n and n/n: the interval's outer limit is the rate itself, never a rounding error
    inside it (a negative error bar in a figure)."""
    from blfquad.campaigns.summary import wilson_interval
    for n in (1, 3, 10, 13, 263):
        lo, hi = wilson_interval(0, n)
        assert lo == 0.0 and 0.0 < hi < 1.0
        lo, hi = wilson_interval(n, n)
        assert hi == 1.0 and 0.0 < lo < 1.0


def test_a_varied_run_flies_exactly_its_values_as_mission_overrides(campaign_file):
    """One way to build a flight: run i of a campaign is `blfquad run` of the mission with the
    run's values as --set overrides (parameters.run_overrides), bit for bit."""
    from blfquad.config import merge
    from blfquad.studies import fly_mission, load_mission

    c = load_campaign(campaign_file, changes={"controllers": ["rsb", "geometric"]})
    f = Flyer(c)
    seed = run_seed(c.spec.seed, 1)
    over = merge(c.spec.overrides, f.overrides(seed, c.sample(seed)))
    assert over["seed"] == seed and "payloads" in over and "start" in over
    mission = load_mission(c.scenario_path, over)
    for flight in fly_mission(mission, ["rsb", "geometric"]).flights:
        row, res = f.fly(1, seed, flight.controller)
        assert np.array_equal(res.x, flight.result.x) and np.array_equal(res.e, flight.result.e)
        assert row["outcome"] == flight.result.outcome.kind.value


def test_the_peak_ratio_figure_labels_two_decades_in_every_panel():
    """Each panel spans at least 0.1 to 1 (a narrow spread of ratios otherwise got one decade
    and matplotlib's crowded minor labels), the bound at 1 drawn, the minor ticks unlabelled."""
    import pyarrow as pa

    from blfquad.campaigns.summary import AXES, plot_peak_ratios

    ratios = {"max_peak_ratio": [0.3, 0.45, 0.6], **{f"peak_ratio.{a}": [0.3, 0.4, 0.5]
                                                     for a in AXES}}
    fig = plot_peak_ratios(pa.table({"controller": ["rsb"] * 3, **ratios}))
    fig.canvas.draw()
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(shown) == 1 + len(AXES)
    for ax in shown:
        lo, hi = ax.get_xlim()
        assert lo <= 0.1 and hi >= 1.0
        assert not any(t.get_text() for t in ax.get_xminorticklabels())
        labelled = [t for t in ax.get_xmajorticklabels() if t.get_text()
                    and lo <= t.get_position()[0] <= hi]
        assert len(labelled) >= 2
