"""Property-based fuzz (hypothesis) of the surfaces issue #27 hardened: every exported
controller's ``update``, the Gymnasium env's ``step`` and ``reset``, and the ``feasibility``
command.  Each generated input either works (a finite command, an observation in the space, a
check that starts) or is refused with one ``ValueError``/``TypeError`` (exit 2 and one line on
the command line) that names the argument; nothing else ever escapes.  Seeded (derandomized)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import blfquad
from blfquad.controllers.base import Controller, OutsideBoundsWarning

FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])

#: entries a hostile array may hold
_VALUES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                    st.sampled_from([1e300, -1e300, 1e-300, 0.0]))
_DTYPES = st.sampled_from([np.float64, np.float32, np.int64, np.bool_, np.complex128, object])


@st.composite
def hostile_arrays(draw, n: int):
    """An array near ``n`` real entries: the right length or not, any dtype, any values."""
    length = draw(st.one_of(st.just(n), st.integers(0, n + 3)))
    shape = draw(st.sampled_from([(length,), (length, 1), (1, length)])) if length else (0,)
    dtype = draw(_DTYPES)
    values = draw(st.lists(_VALUES, min_size=int(np.prod(shape)),
                           max_size=int(np.prod(shape))))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a complex cast, an overflow to float32
        try:
            return np.array(values, dtype=np.float64).astype(dtype).reshape(shape)
        except (OverflowError, ValueError):
            return np.array(values, dtype=object).reshape(shape)


def _exported_controllers() -> dict[str, Controller]:
    """One instance of every controller class ``blfquad`` exports."""
    out = {}
    for name in blfquad.__all__:
        cls = getattr(blfquad, name)
        if not (isinstance(cls, type) and issubclass(cls, Controller)) or cls is Controller:
            continue
        if name == "SymmetricBLF":
            out[name] = cls(0.1)
        elif name == "AsymmetricBLF":
            out[name] = cls(0.1, 0.2)
        elif name == "ComputedTorquePID":
            out[name] = cls(kp=100.0, kd=20.0)
        else:
            out[name] = cls()
    return out


CONTROLLERS = _exported_controllers()


def test_every_exported_controller_is_fuzzed():
    assert len(CONTROLLERS) >= 12


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
@FUZZ
@given(data=st.data())
def test_update_takes_real_vectors_or_names_the_argument(name, data):
    ctrl = CONTROLLERS[name]
    ny, nr, _, _ = ctrl.input_lengths()
    y = data.draw(hostile_arrays(ny), label="measurement")
    r = data.draw(hostile_arrays(nr), label="reference")
    t = data.draw(st.one_of(st.floats(-1e3, 1e3), st.just(float("nan"))), label="t")
    ctrl.reset()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            cmd = ctrl.update(t, y, r)
        except (TypeError, ValueError) as err:
            msg = str(err)
            assert "\n" not in msg.strip()
            # a bad argument, or (the n-DoF BLF raises by default) an error outside the bounds
            assert any(w in msg for w in ("measurement", "reference", "t must",
                                          "outside its bounds")), msg
            return
    said = any(issubclass(w.category, OutsideBoundsWarning) for w in caught)
    assert cmd.values.shape == (ctrl.n_command,)
    assert said or np.all(np.isfinite(cmd.values))


gym = pytest.importorskip("gymnasium")


@pytest.fixture(scope="module")
def env():
    from blfquad.envs import MissionEnv

    return MissionEnv("pipe", duration=0.1)


@FUZZ
@given(action=st.one_of(hostile_arrays(4), st.none(), st.text(max_size=5),
                        st.lists(st.floats(), max_size=5)))
def test_env_step_takes_four_real_numbers_or_names_the_action(env, action):
    env.reset(seed=0)
    try:
        obs, reward, terminated, truncated, info = env.step(action)
    except (TypeError, ValueError) as err:
        assert "action" in str(err) and "\n" not in str(err).strip()
        return
    assert env.observation_space.contains(obs)
    assert np.isfinite(reward) and np.isfinite(info["cost"])
    if not np.all(np.isfinite(np.asarray(action, float))):
        assert terminated  # a non-finite command ends the flight, as on the engine


@FUZZ
@given(x0=hostile_arrays(17))
def test_env_reset_takes_a_flyable_start_or_names_it(env, x0):
    try:
        obs, _ = env.reset(seed=0, options={"x0": x0})
    except (TypeError, ValueError) as err:
        assert "x0" in str(err)
        return
    assert env.observation_space.contains(obs)


class Accepted(BaseException):
    """The feasibility check got as far as evaluating the law."""


@pytest.fixture
def no_checking(monkeypatch):
    import blfquad.analysis.feasibility as F

    def accepted(*a, **k):
        raise Accepted

    monkeypatch.setattr(F, "_Law", accepted)  # the check's first step after its size check


_RATES = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                   st.sampled_from(["1e6", "1e-9", "0", "-2", "abc", "", "2", "1e300"]))
_CONTROLLERS = st.sampled_from(["rsb", "mpc", "cbf", "smc", "nope", "", "rsb,,smc", "geometric"])


@settings(max_examples=15, deadline=None, derandomize=True,  # each loads the mission (~s)
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rate=_RATES, controllers=_CONTROLLERS,
       json=st.sampled_from([None, "", "DIR", "out.json", "/sys/blfquad.json", "F/x.json"]))
def test_feasibility_command_is_one_line_exit_2_or_starts(tmp_path, capsys, no_checking, rate,
                                                          controllers, json):
    from blfquad import cli

    (tmp_path / "DIR").mkdir(exist_ok=True)
    (tmp_path / "F").write_text("a file")
    argv = ["feasibility", "pipe", "--controllers", controllers, "--rate", rate]
    if json is not None:
        argv += ["--json", json if json.startswith("/") or not json else str(tmp_path / json)]
    try:
        rc = cli.main(argv)
    except Accepted:  # it would run: the inputs were sound
        assert float(rate) * 64.0 >= 1.0 and float(rate) * 64.0 + 1 <= 1e4
        assert controllers in ("rsb", "smc", "geometric")
        assert json in (None, "out.json")
        return
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error:"), (rc, err)
