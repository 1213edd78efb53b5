"""The pre-flight rotor-limit check (analysis.feasibility) against flights and against the law.

Every flight here is a short hover of the Pelican carrying a payload from t = 0 (deterministic:
no noise, no wind), so the check's steady-state questions have exact answers to compare with.
"""

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.analysis.feasibility import (
    FeasibilityError,
    RotorLimits,
    check_feasibility,
    feasibility_text,
)
from blfquad.models.quadrotor import load_vehicle
from blfquad.studies import build_controller, fly_mission, mission_from_data

VEHICLE = load_vehicle("pelican")
T_MAX = RotorLimits.of(VEHICLE).max_thrust()


def hover(total_mass: float, nominal: float | None = None, duration: float = 3.0):
    """A hover at 1.5 m with a payload from t = 0 that makes the vehicle ``total_mass`` kg; the
    law's nominal mass ``nominal`` (default the true total)."""
    data = dict(name="hover", duration=duration, vehicle="pelican", controllers=["rsb"],
                nominal=dict(mass=nominal or total_mass, inertia=[0.012, 0.012, 0.023]),
                bounds=dict(position=[0.3, 0.3, 0.16], attitude=[0.5, 0.5, 0.25]),
                start=dict(position=[0.0, 0.0, 1.5]),
                payloads=[dict(name="P", mass=total_mass - VEHICLE.mass, pick_time=0.0)],
                waypoints=[dict(t=0.0, position=[0.0, 0.0, 1.5], stop=True),
                           dict(t=duration, position=[0.0, 0.0, 1.5], stop=True)],
                gains=dict(rsb=dict(eps_p=0.5)))
    return mission_from_data(data, "<test>")


def test_rotor_limits_invert_the_allocation():
    lim = RotorLimits.of(VEHICLE)
    w = np.array([500.0, 600.0, 700.0, 650.0])
    wrench = lim.A @ w ** 2
    assert np.allclose(lim.speeds(wrench), w)
    mx, mn = lim.margins(wrench)
    assert mx == pytest.approx(VEHICLE.max_rot_velocity - 700.0)
    assert mn == pytest.approx(500.0 - VEHICLE.min_rot_velocity)
    assert T_MAX == pytest.approx(4 * VEHICLE.motor_constant * VEHICLE.max_rot_velocity ** 2)
    # a wrench that needs a rotor to pull down: signed speed < 0, negative lower margin
    assert lim.margins([0.5, 1.0, 0.0, 0.0])[1] < 0.0


@pytest.mark.parametrize("ratio, feasible", [(0.90, True), (1.02, False)])
def test_check_agrees_with_the_flight_at_the_thrust_limit(ratio, feasible):
    """Weight at 90 % of the rotors' largest thrust: the check says feasible and the flight
    completes without one clipped step; at 102 % the check says infeasible and the flight
    saturates and leaves its vertical bound."""
    m = hover(ratio * T_MAX / VEHICLE.gravity)
    rep = check_feasibility(m, build_controller(m, "rsb"), rate=2.0)
    assert rep.physically_feasible is feasible and rep.achievable is feasible
    (phase,) = rep.phases
    assert phase.thrust_max == pytest.approx(ratio * T_MAX, rel=1e-9)
    flight = fly_mission(m, ["rsb"]).flights[0]
    if feasible:
        assert flight.result.outcome.ok
        assert flight.result.saturation.steps == 0
    else:
        assert flight.result.outcome.kind.value == "bound violated"
        assert flight.result.saturation.steps > 0
        assert flight.result.e[-1, 2] < -0.9 * 0.16  # it sank to the bound


def test_feasible_fraction_is_where_the_demand_meets_the_rotor_limit():
    """Just inside the reported vertical fraction the law's demand (through the Python door,
    Controller.update) is within the rotors; just beyond it a rotor is above w_max."""
    m = hover(0.9 * T_MAX / VEHICLE.gravity)
    ctrl = build_controller(m, "rsb")
    rep = check_feasibility(m, ctrl, rate=1.0)
    frac = next(f for f in rep.fractions if f.axis == "z" and f.sign == -1)
    assert 0.0 < frac.fraction < 1.0 and frac.limit == "max"
    lim = RotorLimits.of(m.vehicle)
    r = m.reference.evaluate(frac.time)
    for f, inside in ((frac.fraction - 0.003, True), (frac.fraction + 0.003, False)):
        y = np.zeros(L.QY_N)
        y[L.QX_POS] = r[L.QR_POS] - np.array([0.0, 0.0, f * 0.16])
        y[L.QX_QUAT] = (1.0, 0.0, 0.0, 0.0)  # hover: the desired attitude is level
        ctrl.reset()
        u = ctrl.update(frac.time, y, r).values
        assert bool(lim.speeds(u).max() <= VEHICLE.max_rot_velocity) is inside
    # a heavier hover leaves less of the bound usable
    m2 = hover(0.95 * T_MAX / VEHICLE.gravity)
    assert check_feasibility(m2, build_controller(m2, "rsb"), rate=1.0).feasible_fraction("z") \
        < rep.feasible_fraction("z")


@pytest.mark.parametrize("nominal", [1.0, 1.8])
def test_operating_point_is_where_the_flight_settles(nominal):
    """A law whose nominal mass is off settles where its vertical force carries the true weight:
    below the reference for a light nominal model, above it for a heavy one."""
    m = hover(1.455, nominal=nominal, duration=8.0)
    rep = check_feasibility(m, build_controller(m, "rsb"), rate=1.0)
    predicted = rep.phases[0].operating_fraction * 0.16
    assert np.sign(predicted) == np.sign(nominal - 1.455)
    res = fly_mission(m, ["rsb"]).flights[0].result
    settled = res.e[res.t > res.t[-1] - 2.0, 2].mean()
    assert settled == pytest.approx(predicted, rel=0.05)


def test_pipe_mission_report_names_its_limits():
    from blfquad.studies import load_mission

    m = load_mission("pipe", {"duration": 20.0})
    rep = check_feasibility(m, build_controller(m, "rsb"), rate=0.5)
    text = feasibility_text(rep)
    assert "feasible fraction" in text and "838" in text
    # the chapter-3 attitude gains ask more moment than the rotors have long before the bound
    assert rep.feasible_fraction("theta") < 0.2
    assert set(rep.as_dict()["feasible_fraction"]) == set(L.QE_NAMES)


def test_bad_input_is_named():
    m = hover(1.455)
    with pytest.raises(FeasibilityError, match="rate must be > 0 Hz, got 0"):
        check_feasibility(m, build_controller(m, "rsb"), rate=0.0)

    class NotAQuadrotorLaw:
        name, plant_kind, command_level = "arm", "euler_lagrange", "joint_torque"

    with pytest.raises(FeasibilityError, match="quadrotor wrench-level"):
        check_feasibility(m, NotAQuadrotorLaw())


def test_saturation_near_a_bound_is_in_the_mission_table(tmp_path):
    """The summary table says how long the rotors were saturated while an error was within 10 %
    of its bound: 0 for the hover within the rotors, > 0 (and no more than the flight) for the
    one beyond them, whose vertical error sinks to its bound on saturated rotors."""
    import csv

    from blfquad.analysis.feasibility import saturation_near_bounds
    from blfquad.studies import write_mission_outputs

    lim = RotorLimits.of(VEHICLE)
    ok = fly_mission(hover(0.9 * T_MAX / VEHICLE.gravity), ["rsb"])
    assert saturation_near_bounds(ok.flights[0].result, lim) == 0.0
    bad = fly_mission(hover(1.02 * T_MAX / VEHICLE.gravity), ["rsb"])
    f = bad.flights[0]
    near = saturation_near_bounds(f.result, lim)
    assert 0.0 < near <= f.flown_s
    # a looser "near" counts at least as long
    assert saturation_near_bounds(f.result, lim, within=0.5) >= near
    write_mission_outputs(bad, tmp_path, figures=False)
    with open(tmp_path / "summary.csv", newline="") as fh:
        row = next(csv.DictReader(fh))
    assert float(row["saturation_near_bound_s"]) == pytest.approx(near)
    with pytest.raises(ValueError, match="within must be in"):
        saturation_near_bounds(f.result, lim, within=0.0)


def test_cli_prints_the_check_and_writes_json(tmp_path, capsys):
    import json

    from blfquad.cli import main

    out = tmp_path / "feas.json"
    assert main(["feasibility", "pipe", "--controllers", "rsb", "--rate", "0.5",
                 "--set", "duration=8", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "pipe / rsb: ACHIEVABLE" in text and "feasible fraction" in text
    (rep,) = json.loads(out.read_text())
    assert rep["controller"] == "rsb" and rep["w_max"] == VEHICLE.max_rot_velocity
    assert main(["feasibility", "pipe", "--controllers", "nope"]) == 2
    assert main(["feasibility", "pipe", "--rate", "0"]) == 2
    assert "--rate must be > 0 Hz" in capsys.readouterr().err
