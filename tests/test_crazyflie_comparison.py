"""``blfquad reproduce --crazyflie``: the comparison on the crazyflie campaign (quick form)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from blfquad.adapters.crazyflie_firmware import register_if_configured
from blfquad.thesis.baselines import column
from blfquad.thesis.crazyflie import FIRMWARE, crazyflie_spec, run_crazyflie

# a campaign in worker processes (each compiles the engine and, with a tree, imports the
# firmware's bindings): minutes, so in CI's slow run
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    register_if_configured()
    return run_crazyflie(tmp_path_factory.mktemp("cf") / "crazyflie", quick=True, progress=False)


def test_it_flies_the_designed_laws_beside_the_firmwares(quick):
    spec = quick.spec
    assert spec.rate == 1000 and spec.missions == ("crazyflie",)
    fw = [c for c in spec.controllers if c in FIRMWARE]
    assert fw == (list(FIRMWARE) if os.environ.get("CRAZYFLIE_FIRMWARE") else [])
    assert {"rsb", "rsb-c", "geometric"} <= set(spec.controllers)
    assert set(quick.stats["crazyflie"]) == set(spec.controllers)


def test_the_c_law_flies_the_runs_the_compiled_law_flies(quick):
    """rsb-c and rsb end every run alike, with the same peaks to float32 precision."""
    t = quick.table
    ctrl, run = column(t, "controller"), column(t, "run")
    a, b = ctrl == "rsb", ctrl == "rsb-c"
    assert np.array_equal(run[a], run[b])
    assert list(column(t, "outcome")[a]) == list(column(t, "outcome")[b])
    ratio = column(t, "max_peak_ratio")
    np.testing.assert_allclose(ratio[a], ratio[b], rtol=1e-3)


def test_quick_spec_is_short():
    s = crazyflie_spec(quick=True)
    assert s.runs == 2 and s.horizon == {"crazyflie": 4.0}
