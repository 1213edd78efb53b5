"""Loading and validating TOML configuration files.

Every configuration file (vehicle parameters, scenarios, campaigns) is parsed with
:mod:`tomllib` and validated with a pydantic model; a failure raises :class:`ConfigError`, whose
message names the file, the field and the offending value.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import TypeVar

from pydantic import BaseModel, ConfigDict, ValidationError

M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A configuration file or value that cannot be used; the message says which and why."""


class StrictModel(BaseModel):
    """Base of all configuration models: unknown fields are errors, values are immutable."""

    model_config = ConfigDict(extra="forbid", frozen=True)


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
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    return merge(data, overrides)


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
