"""Fuzz (issue #13): seeded mutations of a scenario and a campaign end in exit 2, in one line
naming the mutated field, with no traceback and within a generous time bound each.

Every mutation replaces one field with a value no field accepts (NaN, +-inf, a string for a
number, a boolean for a number, a table for a scalar, a vector of the wrong length), deletes a
required field or adds an unknown one.  Nothing is flown: were a mutation accepted, the patched
flight functions raise :class:`Accepted` and the case fails.
"""

from __future__ import annotations

import json
import math
import random
import signal
import tomllib
from importlib import resources

import pytest

SEED = 20261216
N_SCENARIO = 150
N_CAMPAIGN = 100
TIME_BOUND_S = 20  # per case, generous (a loaded machine); a hang is what it catches


class Accepted(BaseException):
    """A mutation got as far as flying."""


class Hung(BaseException):
    """A case exceeded the time bound."""


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(x)}"
                               for k, x in v.items()) + "}"
    raise TypeError(v)


def dumps(data: dict) -> str:
    """A (one line per top-level key) TOML document of ``data``."""
    return "".join(f"{json.dumps(str(k))} = {_toml_value(v)}\n" for k, v in data.items())


def _leaves(data, path=()):
    """Paths of every scalar or vector leaf (a vector counts as a leaf and its entries too)."""
    if isinstance(data, dict):
        for k, v in data.items():
            yield from _leaves(v, (*path, k))
    elif isinstance(data, list) and data and all(isinstance(x, dict) for x in data):
        for i, v in enumerate(data):
            yield from _leaves(v, (*path, i))
    else:
        yield path, data
        if isinstance(data, list):
            for i, x in enumerate(data):
                yield (*path, i), x


def _get(data, path):
    for p in path:
        data = data[p]
    return data


def _set(data, path, value):
    _get(data, path[:-1])[path[-1]] = value


def _bad_values(value, path):
    """Values that the field at ``path`` (now ``value``) cannot accept."""
    if isinstance(value, bool):
        return ["yes", 2, math.nan, {"x": 1}]
    if isinstance(value, (int, float)):
        return [math.nan, math.inf, -math.inf, "abc", True, {"x": 1}, [1.0]]
    if isinstance(value, str):
        return [{"x": 1}, [1, 2]]
    if isinstance(value, list):
        if value and all(isinstance(x, (int, float)) for x in value):
            bad = [[math.nan] * len(value), "abc", {"x": 1}]
            # a vector (not a list of any length, such as a choice's values) has a length
            return bad + ([value[:-1], [*value, 0.0]] if path[-1] != "values" else [])
        return [{"x": 1}, 3.0]
    return [math.nan]


def _named(path) -> str:
    """The last name in ``path`` (what the message must mention)."""
    names = [p for p in path if isinstance(p, str)]
    return names[-1]


def _mutations(base: dict, rng: random.Random, n: int, skip=()):
    leaves = [(p, v) for p, v in _leaves(base) if p and p[0] not in skip]
    out = []
    while len(out) < n:
        data = json.loads(json.dumps(base))
        kind = rng.random()
        if kind < 0.8:
            path, value = rng.choice(leaves)
            bad = rng.choice(_bad_values(value, path))
            _set(data, path, bad)
            out.append((f"{'.'.join(map(str, path))} = {bad!r}", data, _named(path)))
        elif kind < 0.9:
            key = f"bogus_{rng.randrange(1000)}"
            parent = rng.choice([p for p, v in _leaves(base)] + [()])[:-1] if rng.random() < 0.5 \
                else ()
            parent = tuple(x for x in parent)
            target = _get(data, parent) if parent else data
            if not isinstance(target, dict):
                target, parent = data, ()
            target[key] = 1.0
            out.append((f"unknown {'.'.join(map(str, (*parent, key)))}", data, key))
        else:
            key = rng.choice(sorted(k for k in data if k not in skip))
            del data[key]
            out.append((f"without {key}", data, key))
    return out


SCENARIO = tomllib.loads((resources.files("blfquad.scenarios") / "data" / "pipe.toml")
                         .read_text(encoding="utf-8"))
# fields with a default may be deleted harmlessly: only the required ones are
_REQUIRED = {"name", "duration", "bounds", "start", "waypoints"}
CAMPAIGN = {"name": "fuzz", "scenario": "pipe", "runs": 3, "seed": 1, "controllers": ["rsb"],
            "chunk_size": 2, "record_rate": 10,
            "vary": {"wind.speed": {"dist": "uniform", "low": 0.0, "high": 2.0},
                     "start.dx": {"dist": "normal", "mean": 0.0, "std": 0.01, "low": -0.05,
                                  "high": 0.05},
                     "payload.mass_scale": {"dist": "choice", "values": [0.8, 1.0, 1.2]},
                     "gust.speed": {"dist": "fixed", "value": 1.0},
                     "payload.com_dx": {"dist": "loguniform", "low": 0.001, "high": 0.01}}}


def _cases():
    rng = random.Random(SEED)
    scen = [m for m in _mutations(SCENARIO, rng, 3 * N_SCENARIO,
                                  skip=("description", "gains", "obstacles"))
            if not m[0].startswith("without ") or m[2] in _REQUIRED][:N_SCENARIO]
    camp = [m for m in _mutations(CAMPAIGN, rng, 3 * N_CAMPAIGN, skip=("description",))
            if not m[0].startswith("without ") or m[2] in {"name", "scenario", "runs", "seed"}
            ][:N_CAMPAIGN]
    return [("scenario", *m) for m in scen] + [("campaign", *m) for m in camp]


CASES = _cases()


def test_enough_mutations():
    assert len(CASES) >= 200


@pytest.fixture
def no_flying(monkeypatch):
    import blfquad.campaigns.runner as runner
    import blfquad.studies as studies

    def accepted(*a, **k):
        raise Accepted("the mutation was accepted and would fly")

    monkeypatch.setattr(studies, "fly_mission", accepted)
    monkeypatch.setattr(runner, "run_campaign", accepted)

    def hung(*a):
        raise Hung(f"more than {TIME_BOUND_S} s")

    old = signal.signal(signal.SIGALRM, hung)
    yield
    signal.setitimer(signal.ITIMER_REAL, 0)
    signal.signal(signal.SIGALRM, old)


@pytest.mark.parametrize("what,label,data,field", CASES,
                         ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_mutation_is_one_clean_line(tmp_path, capsys, no_flying, what, label, data, field):
    from blfquad.cli import main

    if what == "scenario":
        path = tmp_path / "scen.toml"
        argv = ["run", str(path), "--out", str(tmp_path / "o")]
    else:
        path = tmp_path / "camp.toml"
        argv = ["sweep", str(path), "--out", str(tmp_path / "o"), "--no-progress"]
    path.write_text(dumps(data), encoding="utf-8")
    signal.setitimer(signal.ITIMER_REAL, TIME_BOUND_S)
    try:
        code = main(argv)
    except Accepted:
        pytest.fail(f"accepted: {label}")
    except Hung:
        pytest.fail(f"hung: {label}")
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
    err = capsys.readouterr().err
    assert "Traceback" not in err, (label, err)
    assert code == 2, (label, err)
    line = err.strip().splitlines()[-1]
    assert field in line, (label, line)
