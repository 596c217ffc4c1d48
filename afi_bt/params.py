"""Parameter dataclasses: build them from YAML or command-line values, validate, describe.

A plugin's (or behaviour's) parameters are a dataclass with defaults, units in the field names and checks in
`__post_init__` (raise ValueError with a sentence a user can act on). This module is the one place that turns
loose values (YAML scalars, `--set` strings) into such a dataclass.
"""

from __future__ import annotations

import dataclasses
import difflib
import types
import typing
from collections.abc import Mapping
from typing import Any

import yaml


class ParameterError(ValueError):
    """A parameter is unknown, of the wrong type, or fails validation.

    Attributes:
        key: the parameter at fault (None when the whole set is wrong).
        choices: valid alternatives, closest match first (may be empty).
    """

    def __init__(self, message: str, key: str | None = None, choices: list[str] | None = None) -> None:
        super().__init__(message)
        self.key = key
        self.choices = choices or []


@dataclasses.dataclass(frozen=True)
class ParamInfo:
    """One parameter as `afi plugins` lists it."""

    name: str
    type: str
    default: Any
    doc: str


def closest_first(word: str, choices: typing.Iterable[str]) -> list[str]:
    """All `choices`, the ones most like `word` first (for "did you mean" lists)."""
    choices = sorted(set(choices))
    if not choices:
        return []
    return difflib.get_close_matches(word, choices, n=len(choices), cutoff=0.0) or choices


def _type_name(tp: Any) -> str:
    """A readable type: `float`, `float | None`, `one of 'a', 'b'`, `tuple[str, ...]`."""
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " | ".join("None" if a is type(None) else _type_name(a) for a in typing.get_args(tp))
    if origin is not None:
        return str(tp).replace("typing.", "")
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Turn a YAML/CLI value into `tp`, or raise ParameterError naming `key`."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, key)
            except ParameterError as exc:
                errors.append(str(exc))
        raise ParameterError(f"parameter '{key}': {value!r} is not a {_type_name(tp)}", key=key)
    if origin is typing.Literal:
        allowed = [str(a) for a in typing.get_args(tp)]
        if value not in typing.get_args(tp):
            raise ParameterError(
                f"parameter '{key}': {value!r} is not one of {allowed}",
                key=key,
                choices=closest_first(str(value), allowed),
            )
        return value
    if origin in (tuple, list):
        if isinstance(value, str):
            value = yaml.safe_load(value)
        if not isinstance(value, list | tuple):
            raise ParameterError(f"parameter '{key}': expected a list, got {value!r}", key=key)
        args = typing.get_args(tp)
        if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key) for v in value)
        if origin is tuple and args:
            if len(args) != len(value):
                raise ParameterError(
                    f"parameter '{key}': expected {len(args)} values, got {len(value)}", key=key
                )
            return tuple(_coerce(v, a, key) for v, a in zip(value, args, strict=True))
        inner = args[0] if args else Any
        return [_coerce(v, inner, key) for v in value]
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ParameterError(f"parameter '{key}': expected a mapping, got {value!r}", key=key)
        return dict(value)
    if tp is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no", "1", "0"):
            return value.lower() in ("true", "yes", "1")
        raise ParameterError(f"parameter '{key}': expected true or false, got {value!r}", key=key)
    if tp is int:
        if isinstance(value, bool):
            raise ParameterError(f"parameter '{key}': expected an integer, got {value!r}", key=key)
        if isinstance(value, int):
            return value
        if isinstance(value, str):
            try:
                return int(value)
            except ValueError:
                pass
        raise ParameterError(f"parameter '{key}': expected an integer, got {value!r}", key=key)
    if tp is float:
        if isinstance(value, bool):
            raise ParameterError(f"parameter '{key}': expected a number, got {value!r}", key=key)
        if isinstance(value, int | float):
            return float(value)
        if isinstance(value, str):
            try:
                return float(value)
            except ValueError:
                pass
        raise ParameterError(f"parameter '{key}': expected a number, got {value!r}", key=key)
    if tp is str:
        if isinstance(value, str):
            return value
        raise ParameterError(f"parameter '{key}': expected a string, got {value!r}", key=key)
    return value


def _field_docs(cls: type) -> dict[str, str]:
    """Per-field docs from the class docstring's `Attributes:` / `Args:` section (LeRobot style)."""
    docs: dict[str, str] = {}
    current = None
    in_section = False
    for raw in (cls.__doc__ or "").splitlines():
        line = raw.strip()
        if line in ("Attributes:", "Args:", "Parameters:"):
            in_section = True
            continue
        if not in_section or not line:
            continue
        name, sep, rest = line.partition(":")
        if sep and name.isidentifier() and name in {f.name for f in dataclasses.fields(cls)}:
            current = name
            docs[name] = rest.strip()
        elif current:
            docs[current] += " " + line
    return docs


def build_params(cls: type, values: Mapping[str, Any] | None) -> Any:
    """Construct the dataclass `cls` from loose `values`, coercing types and running its validation.

    Raises:
        ParameterError: naming the unknown or invalid key and, for an unknown one, the valid names.
    """
    values = dict(values or {})
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for key, value in values.items():
        if key not in fields:
            choices = closest_first(key, fields)
            raise ParameterError(
                f"unknown parameter '{key}' for {cls.__name__}; valid: {', '.join(choices) or '(none)'}",
                key=key,
                choices=choices,
            )
        kwargs[key] = _coerce(value, hints.get(key, Any), key)
    try:
        return cls(**kwargs)
    except ParameterError:
        raise
    except (ValueError, TypeError) as exc:
        # Validation in __post_init__ says what is wrong; find the key it names, if any.
        message = str(exc)
        culprit = next((k for k in fields if f"'{k}'" in message or message.startswith(k)), None)
        raise ParameterError(f"{cls.__name__}: {message}", key=culprit) from exc


def describe_params(cls: type | None) -> list[ParamInfo]:
    """The parameters of dataclass `cls` with type, default and doc, in declaration order."""
    if cls is None:
        return []
    hints = typing.get_type_hints(cls)
    docs = _field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = None
        if isinstance(default, tuple):
            default = list(default)
        out.append(ParamInfo(f.name, _type_name(hints.get(f.name, Any)), default, docs.get(f.name, "")))
    return out


def params_as_dict(params: Any) -> dict[str, Any]:
    """A parameter dataclass as a plain dict (for logs and JSON)."""
    if dataclasses.is_dataclass(params) and not isinstance(params, type):
        return dataclasses.asdict(params)
    return {}
