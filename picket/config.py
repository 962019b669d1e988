"""Typed config: frozen dataclasses loaded from TOML dicts, rejecting unknown keys.

``load(cls, data)`` builds ``cls`` from a dict, recursing into nested dataclasses and tuples of
them. Every error is a :class:`ConfigError` whose message names the field path (``robots.v_max``).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints


class ConfigError(ValueError):
    """A bad config value. ``str(e)`` is one line naming the field."""

    def __init__(self, path: str, msg: str):
        self.path = path
        self.msg = msg
        super().__init__(f"{path}: {msg}" if path else msg)


#: Magnitude bounds of a number in an input file (hostile input: derived values must not overflow).
MAX_FLOAT = 1e12
MAX_INT = 2**63


def _join(path: str, key: str | int) -> str:
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def _convert(tp: Any, value: Any, path: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errs = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, path)
            except ConfigError as e:
                errs.append(e.msg)
        raise ConfigError(path, "; ".join(errs) or "bad value")
    if origin is typing.Literal:
        if value not in get_args(tp):
            raise ConfigError(path, f"must be one of {list(get_args(tp))}, not {value!r}")
        return value
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return load(tp, value, path)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(path, f"must be a list, not {type(value).__name__}")
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, _join(path, i)) for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(path, f"must have {len(args)} elements, not {len(value)}")
        return tuple(_convert(a, v, _join(path, i)) for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(path, f"must be a table, not {type(value).__name__}")
        return dict(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(path, f"must be a number, not {value!r}")
        try:
            f = float(value)
        except OverflowError:
            raise ConfigError(path, f"must be within ±{MAX_FLOAT:g}, not {value!r}") from None
        if f != f or f in (float("inf"), float("-inf")):
            raise ConfigError(path, f"must be finite, not {value!r}")
        if abs(f) > MAX_FLOAT:  # no length, time or speed of a scenario is near this; beyond, derived
            raise ConfigError(path, f"must be within ±{MAX_FLOAT:g}, not {value!r}")  # values overflow
        return f
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(path, f"must be an integer, not {value!r}")
        if abs(value) > MAX_INT:
            raise ConfigError(path, f"must be within ±2^63, not {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(path, f"must be true or false, not {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(path, f"must be a string, not {value!r}")
        return value
    raise ConfigError(path, f"unsupported type {tp}")


def load(cls: type, data: Any, path: str = "") -> Any:
    """Build the frozen dataclass ``cls`` from ``data``; unknown keys are an error."""
    if not isinstance(data, dict):
        raise ConfigError(path, f"must be a table, not {type(data).__name__}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    for key in data:
        if key not in fields:
            raise ConfigError(_join(path, key), f"unknown key (allowed: {', '.join(sorted(fields))})")
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], _join(path, name))
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ConfigError(_join(path, name), "required key is missing")
    try:
        return cls(**kwargs)
    except ConfigError as e:
        if path and not e.path.startswith(path):
            raise ConfigError(_join(path, e.path) if e.path else path, e.msg) from None
        raise


def to_dict(obj: Any) -> Any:
    """The inverse of :func:`load`, for writing the resolved config."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    return obj


#: A scenario or experiment file larger than this is refused unread (hostile input).
MAX_INPUT_BYTES = 16 * 1024 * 1024


def read_text(path: str | Path, what: str) -> str:
    """The text of an input file, or ConfigError naming ``what``: missing, unreadable, too large,
    not UTF-8."""
    p = Path(path)
    try:
        if not p.is_file():
            raise ConfigError(what, f"file not found: {path}")
        if p.stat().st_size > MAX_INPUT_BYTES:
            raise ConfigError(what, f"file larger than {MAX_INPUT_BYTES} bytes: {path}")
        return p.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(what, f"not UTF-8 text (byte {e.start}): {path}") from None
    except OSError as e:
        raise ConfigError(what, f"cannot read {path}: {e.strerror or e}") from None


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """A TOML input file as a table, or ConfigError naming ``what`` (see read_text)."""
    import tomllib  # noqa: PLC0415 - compiles its regexes (~5 ms); the run's processes read JSON only

    text = read_text(path, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(what, f"TOML syntax error: {e}") from None
    except RecursionError:
        raise ConfigError(what, "TOML nested too deeply") from None
