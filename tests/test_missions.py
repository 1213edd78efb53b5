"""Chapter-3 missions: scenario validation, the RSB in the pipe and ring missions, the assumption
check and the CLI."""

import json

import numpy as np
import pytest

from blfquad.config import ConfigError
from blfquad.studies import fly_mission
from blfquad.studies import load_mission as load_scenario


@pytest.mark.parametrize("scenario", ["pipe", "ring"])
def test_rsb_keeps_every_error_inside_its_bounds_in_the_designed_reading(scenario):
    """m̄, J̄ by the thesis's Assumption-2 remark for the mission's payload range, ε from the
    design rule (docs/design.md): nothing read off flights."""
    from blfquad.studies.readings import load_reading

    mission, _ = load_reading(scenario, "designed")
    assert mission.nominal.mass == pytest.approx(2 * 1.055 * 1.855 / (1.055 + 1.855), abs=1e-4)
    report = fly_mission(mission, ["rsb"])
    (flight,) = report.flights
    res = flight.result
    assert res.outcome.ok, res.outcome
    assert res.t[-1] == pytest.approx(mission.spec.duration)
    assert np.all(res.peak_ratio < 1.0), res.peak_ratio  # strictly inside, at control rate
    assert not flight.hit_obstacles
    assert [d.target for d in flight.drops] == ["B1", "B2"] and all(d.hit for d in flight.drops)


def test_with_the_thesis_nominal_mass_the_assumption_check_says_why_there_is_no_guarantee():
    """The thesis's m̄ = 2 kg on the 1.055 kg Pelican violates Assumption 2 (E_p = 0.3)."""
    mission = load_scenario("pipe", {"duration": 2.0})
    report = fly_mission(mission, ["rsb"])
    rep = report.flights[0].assumptions
    mass = [i for i in rep.items if i.name == "mass ratio, without payload"][0]
    assert not mass.holds
    assert mass.value == pytest.approx(2.0 / 1.055 - 1.0, rel=1e-9)
    assert not rep.holds and "FAIL" in rep.lines()[0]


def test_a_law_without_a_blf_theorem_gets_no_assumption_line():
    """geometric has no BLF theorem: nothing is checked, so no line may say its assumptions
    hold (issue #28, item 5); the RSB beside it is still checked and says so."""
    from blfquad.studies import mission_text

    mission = load_scenario("pipe", {"duration": 0.5})
    report = fly_mission(mission, ["rsb", "geometric"])
    rsb, geo = report.flights
    assert geo.assumptions.items == [] and geo.assumptions.lines() == []
    assert geo.assumptions.as_dict()["holds"] is None
    assert rsb.assumptions.items and rsb.assumptions.lines()[0].startswith("rsb: ")
    text = mission_text(report, [])
    assert "geometric: the theorem" not in text and "rsb: the theorem" in text


@pytest.mark.parametrize("override, field", [
    ({"bounds": {"position": [0.3, -0.3, 0.16]}}, "bounds.position"),
    ({"controllers": ["rsb", "pid9000"]}, "pid9000"),
    ({"start": {"position": [0.0, 0.5, 1.5]}}, "start.position"),
    ({"gains": {"rsb": {"E_p": 1.2}}}, "E_p"),
    ({"rates": {"control": 300}}, "rates.control"),
    ({"duration": -3.0}, "duration"),
    ({"speed": 3.0}, "speed"),
])
def test_bad_scenario_values_fail_naming_the_field(override, field):
    with pytest.raises(ConfigError) as err:
        load_scenario("pipe", override)
    assert field in str(err.value)


def test_a_reference_that_runs_into_an_obstacle_is_a_scenario_error(tmp_path):
    text = (load_scenario("pipe").source and open(load_scenario("pipe").source).read())
    text = text.replace("position = [3.5, 0.0, 1.5]   # pipe 1 middle",
                        "position = [3.5, 0.6, 1.5]   # pipe 1 middle", 1)
    path = tmp_path / "bent.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="reference itself touches pipe 1"):
        load_scenario(path)


def test_cli_runs_a_short_mission_and_writes_its_results(tmp_path, capsys):
    from blfquad.cli import main

    code = main(["run", "pipe", "--duration", "3", "--controllers", "rsb,geometric",
                 "--set", "gains.rsb.mass=1.33", "--out", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "thesis" in out and "rsb" in out and "geometric" in out
    report = json.loads((tmp_path / "report.json").read_text())
    assert {r["controller"] for r in report["summary"]} == {"rsb", "geometric"}
    for name in ("errors.csv", "summary.csv", "path3d.png", "position_errors.png",
                 "attitude_errors.png", "control_inputs.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert main(["run", "pipe", "--controllers", "lqr", "--out", str(tmp_path)]) == 2
    assert main(["run", str(tmp_path / "missing.toml"), "--out", str(tmp_path)]) == 2
    assert main(["run", "pipe", "--set", "rates.control=7", "--out", str(tmp_path)]) == 2


def test_cli_runs_the_tray_study_and_writes_both_tables(tmp_path, capsys):
    from blfquad.cli import main

    assert main(["run", "tray", "--duration", "2", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "velocity and attitude-rate errors" in out and "fsblf" in out
    report = json.loads((tmp_path / "report.json").read_text())
    assert {r["controller"] for r in report["rates"]} >= {"fsblf", "smc"}
    thesis = [r for r in report["rates"] if r["source"] == "thesis"]
    # printed beside ours, never asserted on ours
    assert [r["rms_vx"] for r in thesis] == [0.21, 0.19]
    for name in ("rate_errors.csv", "velocity_errors.png", "attitude_rate_errors.png"):
        assert (tmp_path / name).stat().st_size > 0
    # 60 Hz capture cannot be read by a 100 Hz controller: a bad-input exit naming both rates
    assert main(["run", "tray", "--set", "rates.control=100", "--set", "rates.physics=1200",
                 "--out", str(tmp_path)]) == 2
    assert "mocap.rate" in capsys.readouterr().err


def test_a_full_state_law_flown_alone_writes_every_figure(tmp_path):
    """Its twelve reported errors must not stretch the six position/attitude bounds."""
    from blfquad.studies import write_mission_outputs

    report = fly_mission(load_scenario("tray", {"duration": 0.5}), ["fsblf-nominal"])
    names = {p.name for _, p in write_mission_outputs(report, tmp_path).figures}
    assert {"position_errors.png", "attitude_errors.png"} <= names
