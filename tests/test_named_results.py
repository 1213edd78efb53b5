"""Named results: signals of a run by name and unit, as a DataFrame and as Parquet."""

from __future__ import annotations

import numpy as np
import pytest

from blfquad import layout as L
from blfquad.sim.result import signal_layout


@pytest.fixture(scope="module")
def quad():
    from blfquad.studies import fly_mission, load_mission

    rep = fly_mission(load_mission("pipe", {"duration": 0.5}), ["smc"])
    return rep.flights[0].result


@pytest.fixture(scope="module")
def arm():
    from blfquad.studies.manipulator import symmetric_study

    return symmetric_study(duration=0.2).runs[0].result


def test_quadrotor_signals_have_names_and_units(quad):
    assert quad.names[:4] == ("t", "x", "y", "z")
    np.testing.assert_array_equal(quad.signal("z"), quad.x[:, L.QX_POS][:, 2])
    np.testing.assert_array_equal(quad.signal("thrust"), quad.u[:, L.QU_THRUST])
    np.testing.assert_array_equal(quad.signal("e_theta"), quad.e[:, 4])
    np.testing.assert_array_equal(quad.signal("z_d"), quad.r[:, 2])
    assert quad.units["z"] == "m" and quad.units["wx"] == "rad/s"
    assert quad.units["thrust"] == "N" and quad.units["t"] == "s"
    assert set(quad.units) == set(quad.names)
    assert len(set(quad.names)) == len(quad.names)
    assert len(quad.names) == 1 + sum(a.shape[1] for a in (quad.x, quad.r, quad.u, quad.e))


def test_unknown_name_lists_the_known_ones(quad):
    with pytest.raises(KeyError, match="known: t, x, y, z"):
        quad.signal("altitude")


def test_manipulator_signals(arm):
    assert "q1" in arm.names and "tau2" in arm.names and "e_q1" in arm.names
    np.testing.assert_array_equal(arm.signal("dq2"), arm.x[:, 3])
    assert arm.units["tau1"] == "N m"


def test_to_frame(quad):
    pd = pytest.importorskip("pandas")
    df = quad.to_frame()
    assert isinstance(df, pd.DataFrame)
    assert df.index.name == "t" and len(df) == quad.n
    assert list(df.columns) == list(quad.names[1:])
    np.testing.assert_array_equal(df["y"].to_numpy(), quad.signal("y"))
    assert df.attrs["units"]["vx"] == "m/s" and df.attrs["controller"] == "smc"


def test_to_parquet_round_trip(quad, tmp_path):
    import pyarrow.parquet as pq

    path = tmp_path / "run.parquet"
    quad.to_parquet(path)
    table = pq.read_table(path)
    assert table.column_names == list(quad.names)
    np.testing.assert_array_equal(table.column("x").to_numpy(), quad.signal("x"))
    assert table.schema.field("thrust").metadata[b"unit"] == b"N"
    assert table.schema.metadata[b"controller"] == b"smc"


def test_generic_widths_get_plain_names():
    rows = signal_layout(3, 2, 1, 1)
    assert [r[0] for r in rows] == ["x0", "x1", "x2", "r0", "r1", "u0", "e0"]
