"""Loading and validating TOML configuration files.

Every configuration file (vehicle parameters, scenarios, campaigns) is parsed with
:mod:`tomllib` and validated with a pydantic model; a failure raises :class:`ConfigError`, whose
message names the file, the field and the offending value.
"""

from __future__ import annotations

import math
import os
import stat
import tomllib
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from ._cache import note_read

M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A configuration file or value that cannot be used; the message says which and why."""


def _some_member(annotation: Any, leaf) -> bool:
    """``leaf(annotation)``, or of any member of a union / ``Annotated`` around it."""
    if leaf(annotation):
        return True
    if typing.get_origin(annotation) in (typing.Union, types.UnionType, typing.Annotated):
        return any(_some_member(a, leaf) for a in typing.get_args(annotation))
    return False


def _admits_bool(annotation: Any) -> bool:
    return _some_member(annotation, lambda a: a is bool or a is Any)


def _admits_str(annotation: Any) -> bool:
    return _some_member(annotation, lambda a: a is str or a is Any
                        or typing.get_origin(a) is typing.Literal)


def _is_number(annotation: Any) -> bool:
    return _some_member(annotation, lambda a: a in (int, float))


def _is_vector(annotation: Any) -> bool:
    """A tuple or list of numbers (possibly inside an optional)."""
    origin = typing.get_origin(annotation)
    if origin in (tuple, list):
        args = [a for a in typing.get_args(annotation) if a is not Ellipsis]
        return bool(args) and all(_is_number(a) and not _admits_bool(a) for a in args)
    if origin in (typing.Union, types.UnionType):
        return any(_is_vector(a) for a in typing.get_args(annotation))
    return False


class StrictModel(BaseModel):
    """Base of all configuration models: unknown fields are errors, values are immutable, every
    float is finite (NaN and infinities are refused) and a boolean is not a number
    (``physics = true`` is an error, not 1 Hz)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_bool_numbers(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for name, f in cls.model_fields.items():
                v = data.get(name)
                if isinstance(v, bool) and _is_number(f.annotation) and not _admits_bool(
                        f.annotation):
                    raise ValueError(f"{name} = {str(v).lower()}: expected a number, not a "
                                     f"boolean")
                if isinstance(v, str) and _is_number(f.annotation) and not _admits_str(
                        f.annotation):  # index = "0" is not the integer 0
                    raise ValueError(f"{name} = {v!r}: expected a number, not a string")
                if (isinstance(v, (list, tuple)) and any(isinstance(x, str) for x in v)
                        and _is_vector(f.annotation)):
                    raise ValueError(f"{name}: expected numbers, not strings, got {list(v)}")
                if (isinstance(v, (list, tuple)) and any(isinstance(x, bool) for x in v)
                        and _is_vector(f.annotation)):
                    raise ValueError(f"{name}: expected numbers, not booleans, got "
                                     f"{[str(x).lower() if isinstance(x, bool) else x for x in v]}")
        return data


# ---------------------------------------------------------------------------------------------
# limits: what a run or a campaign may ask for before any work starts
# ---------------------------------------------------------------------------------------------
class MissingExtra(ImportError, ValueError):
    """An optional dependency (an extra of ``pip install 'blfquad[...]'``) is not installed; the
    message names the extra.  Also a ``ValueError``: the command line reports it as input the
    user can fix (exit 2, one line), as ``README.md`` says."""


@dataclass(frozen=True)
class Limit:
    """An upper bound on the size of the work, raised by the environment variable ``env``."""

    env: str
    default: float
    what: str

    @property
    def value(self) -> float:
        text = os.environ.get(self.env)
        if text:
            try:
                v = float(text)
            except ValueError:
                raise ConfigError(f"{self.env} = {text!r}: expected a number") from None
            if v > 0 and not math.isnan(v):
                return v
            raise ConfigError(f"{self.env} = {text!r}: expected a number > 0")
        return self.default

    def check(self, estimate: float, where: str) -> None:
        """Raise ``ValueError`` (with the estimate, the limit and how to raise it) if over."""
        if not estimate <= self.value:
            raise ValueError(f"{where}: {estimate:.3g} {self.what}, over the limit of "
                             f"{self.value:.3g} (set the environment variable {self.env} to "
                             f"raise it)")


#: physics steps of one flight (duration x rates.physics): 1e8 is ~1e5 s at 1 kHz, minutes of CPU
MAX_FLIGHT_STEPS = Limit("BLFQUAD_MAX_FLIGHT_STEPS", 1e8, "physics steps per flight")
#: recorded trajectory of one flight, bytes (duration x rates.record x ~70 floats)
MAX_RECORD_BYTES = Limit("BLFQUAD_MAX_RECORD_BYTES", 2 * 1024**3, "bytes of recorded trajectory")
#: waypoints of a minimum-snap reference (its dense solve grows with their square)
MAX_WAYPOINTS = Limit("BLFQUAD_MAX_WAYPOINTS", 1000, "waypoints")
#: sampled runs of a campaign
MAX_RUNS = Limit("BLFQUAD_MAX_RUNS", 1e6, "runs")
#: physics steps of a whole campaign (runs x controllers x steps per flight): 1e11 is about a
#: day on one core
MAX_CAMPAIGN_STEPS = Limit("BLFQUAD_MAX_CAMPAIGN_STEPS", 1e11, "physics steps in the campaign")
#: reference samples of one pre-flight feasibility check (duration x rate): each costs ~0.1 s
#: (the law at the bounds, scanned), so 1e4 is minutes of CPU
MAX_FEASIBILITY_SAMPLES = Limit("BLFQUAD_MAX_FEASIBILITY_SAMPLES", 1e4,
                                "reference samples of the feasibility check")
#: bytes a recorded sample takes (state, reference, command, error, bounds; generous)
RECORD_SAMPLE_BYTES = 8 * 80


def check_flight_size(duration: float, physics: int, record: int, waypoints: int | None = None,
                      whole_steps: bool = False) -> None:
    """Refuse (``ValueError`` naming the fields) a flight too large to simulate here; with
    ``whole_steps``, also a duration that is not a whole number (>= 1) of physics steps (a
    mission file's, checked on load rather than when it flies)."""
    steps = duration * physics
    if whole_steps and not (steps >= 1.0 - 1e-9 and abs(steps - round(steps)) <= 1e-6 *
                            max(1.0, steps)):
        raise ValueError(f"duration = {duration:g} s is not a whole number (>= 1) of physics "
                         f"steps at rates.physics = {physics} Hz (give a multiple of "
                         f"{1.0 / physics:g} s)")
    MAX_FLIGHT_STEPS.check(duration * physics, f"duration = {duration:g} s at rates.physics = "
                           f"{physics} Hz")
    MAX_RECORD_BYTES.check(duration * record * RECORD_SAMPLE_BYTES,
                           f"duration = {duration:g} s at rates.record = {record} Hz")
    if waypoints is not None:
        MAX_WAYPOINTS.check(waypoints, "waypoints")


def check_feasibility_size(duration: float, rate: float) -> None:
    """Refuse (``ValueError`` naming the rate) a feasibility check too large to run here, or one
    whose rate samples the reference fewer than twice."""
    if not (duration * rate >= 1.0):
        raise ValueError(f"rate = {rate:g} Hz samples the mission's {duration:g} s reference "
                         f"fewer than twice: give a rate >= {1.0 / duration:.3g} Hz")
    MAX_FEASIBILITY_SAMPLES.check(duration * rate + 1, f"rate = {rate:g} Hz over the mission's "
                                  f"{duration:g} s")


def describe_validation_error(err: ValidationError, source: str) -> str:
    """Turn a pydantic error into one line per problem: ``source: field.path = value: reason``."""
    lines = []
    for item in err.errors():
        field = ".".join(str(part) for part in item["loc"]) or "<root>"
        value = item.get("input")
        if item["type"] == "extra_forbidden":
            lines.append(f"{source}: unknown field '{field}'")
        elif item["type"] == "missing":
            lines.append(f"{source}: missing field '{field}'")
        else:
            msg = item["msg"].removeprefix("Value error, ")
            shown = repr(value)
            if not item["loc"]:  # a check across fields: its message names them
                lines.append(f"{source}: {msg}")
            elif isinstance(value, dict) or len(shown) > 80:  # a whole table: name it only
                lines.append(f"{source}: {field}: {msg}")
            else:
                lines.append(f"{source}: {field} = {shown}: {msg}")
    return "\n".join(lines)


def validate(model: type[M], data: dict, source: str) -> M:
    """Validate ``data`` against ``model``; raise :class:`ConfigError` naming field and value."""
    try:
        return model.model_validate(data)
    except ValidationError as err:
        raise ConfigError(describe_validation_error(err, source)) from None


def merge(base: dict, extra: dict | None) -> dict:
    """``extra`` merged over ``base``: nested tables key by key, anything else replaced."""
    out = dict(base)
    for k, v in (extra or {}).items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def read_toml(path: str | Path, overrides: dict | None = None) -> dict:
    """Parse a TOML file and :func:`merge` ``overrides`` over it.

    Raises :class:`ConfigError` for a missing file or invalid TOML.
    """
    return merge(loads_toml(read_text(path), path), overrides)


#: largest configuration file read (a scenario or campaign is a few kB)
MAX_FILE_BYTES = 16 * 1024**2


def read_text(path: str | Path, what: str = "file") -> str:
    """A configuration file's text, or a :class:`ConfigError` saying what is wrong with it.

    Refuses (without blocking) a folder, a FIFO or device, a file too large to be a
    configuration, one that is not UTF-8 text (a binary) and one that cannot be read.
    """
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the {what}: {err.strerror or err}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"{path}: is a folder, not a {what}")
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(f"{path}: not a regular file (a FIFO, socket or device); give a "
                          f"{what}")
    if st.st_size > MAX_FILE_BYTES:
        raise ConfigError(f"{path}: {st.st_size} bytes is too large for a {what} (limit "
                          f"{MAX_FILE_BYTES} bytes)")
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the {what}: {err.strerror or err}") from None
    note_read(path, data)  # a result kept while this file is read depends on it
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a text file (not UTF-8 at byte {err.start}); give a "
                          f"{what} in TOML") from None
    if "\x00" in text:
        raise ConfigError(f"{path}: not a text file (it holds NUL bytes); give a {what} in TOML")
    return text


def loads_toml(text: str, source: str | Path) -> dict:
    """Parse TOML text; a :class:`ConfigError` naming ``source`` if it is not valid TOML."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{source}: not valid TOML: {err}") from None


def load_toml(model: type[M], path: str | Path, overrides: dict | None = None) -> M:
    """Read a TOML file, merge ``overrides`` and validate it against ``model``."""
    return validate(model, read_toml(path, overrides), str(path))


def parse_assignments(items, option: str = "--set") -> dict:
    """``KEY.PATH=VALUE`` strings (VALUE a TOML literal, else a bare string) into nested
    overrides, e.g. ``["gains.rsb.mass=1.33"]`` -> ``{"gains": {"rsb": {"mass": 1.33}}}``.

    Raises :class:`ConfigError` naming the option for an item without ``=``.
    """
    out: dict = {}
    for item in items or ():
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"{option} expects KEY=VALUE, got {item!r}")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text  # a bare word: a string
        node = out
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"{option} {item!r}: {part!r} is set both as a value and a table")
        node[parts[-1]] = value
    return out


def user_overrides(files=(), sets=()) -> dict:
    """What a user set on a command line: each ``--overrides FILE`` (a TOML file of mission
    values, e.g. the one ``blfquad design`` writes) merged in order, then every ``--set``
    assignment over them (:func:`parse_assignments`).

    Raises :class:`ConfigError` naming the file or the option."""
    out: dict = {}
    for path in files or ():
        out = merge(out, read_toml(path))
    return merge(out, parse_assignments(sets))

