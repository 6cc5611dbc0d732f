"""Typed configs to and from plain data and YAML: the checked conversion every config takes.

Generic over frozen dataclasses: unknown keys are errors naming the valid ones, values are
coerced to the annotated types or refused, and dotted overrides are applied to a config's
plain form and checked again.
"""

from __future__ import annotations

import dataclasses
import types
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

import yaml

from rta_ablation.errors import UserError


class TrainingConfigError(UserError, ValueError):
    """A run was asked for with an unknown name, key or an invalid value."""


OMITTED_WHEN_EMPTY = "omitted_when_empty"
"""Field metadata key: `to_dict` leaves the field out while it is empty, so adding such a
field changes neither the saved configs nor the hashed ids of the runs that do not use it."""

OMITTED_WHEN_DEFAULT = "omitted_when_default"
"""Field metadata key: `to_dict` leaves the field out while it equals its default, for the
same reason as `OMITTED_WHEN_EMPTY` (for fields whose default is not empty, e.g. 1.0)."""


def _omitted(f: dataclasses.Field[Any], value: Any) -> bool:
    """Whether `to_dict` leaves the field with this value out."""
    if f.metadata.get(OMITTED_WHEN_EMPTY):
        return not value
    return bool(f.metadata.get(OMITTED_WHEN_DEFAULT)) and value == f.default


def to_dict(obj: Any, omit: bool = True) -> Any:
    """Plain-data form of a config dataclass (tuples become lists), ready for YAML.

    Args:
        obj: a config dataclass (or plain data inside one).
        omit: leave out the fields marked `OMITTED_WHEN_EMPTY` while empty and those marked
            `OMITTED_WHEN_DEFAULT` while at their default (False: every field).
    """
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_dict(getattr(obj, f.name), omit)
            for f in dataclasses.fields(obj)
            if not (omit and _omitted(f, getattr(obj, f.name)))
        }
    if isinstance(obj, (tuple, list)):
        return [to_dict(v, omit) for v in obj]
    if isinstance(obj, Mapping):
        return {str(k): to_dict(v, omit) for k, v in obj.items()}
    return obj


def _is_union(tp: Any) -> bool:
    return get_origin(tp) in (Union, types.UnionType)


def _coerce(tp: Any, value: Any, where: str) -> Any:
    """Convert a YAML value to the annotated type `tp`, or raise TrainingConfigError."""
    if _is_union(tp):
        options = get_args(tp)
        if value is None:
            if type(None) in options:
                return None
            raise TrainingConfigError(f"{where} must not be null")
        errors = []
        for option in (o for o in options if o is not type(None)):
            try:
                return _coerce(option, value, where)
            except TrainingConfigError as err:
                errors.append(str(err))
        raise TrainingConfigError("; ".join(errors))
    origin = get_origin(tp)
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise TrainingConfigError(f"{where} must be one of {list(choices)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, Mapping):
            raise TrainingConfigError(f"{where} must be a mapping, got {value!r}")
        return from_dict(tp, value, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise TrainingConfigError(f"{where} must be a list, got {value!r}")
        (item,) = get_args(tp)[:1]
        return tuple(_coerce(item, v, f"{where}[{i}]") for i, v in enumerate(value))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise TrainingConfigError(f"{where} must be a mapping, got {value!r}")
        return dict(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise TrainingConfigError(f"{where} must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TrainingConfigError(f"{where} must be an int, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool):
            raise TrainingConfigError(f"{where} must be a number, got {value!r}")
        if isinstance(value, (int, float)):
            return float(value)
        if isinstance(value, str):
            # YAML 1.1 reads "1e-3" (no dot) as a string.
            try:
                return float(value)
            except ValueError:
                pass
        raise TrainingConfigError(f"{where} must be a number, got {value!r}")
    if tp is str:
        if not isinstance(value, str):
            raise TrainingConfigError(f"{where} must be a string, got {value!r}")
        return value
    if tp is Any:
        return value
    raise TypeError(f"unsupported config field type {tp!r} at {where}")


def from_dict(cls: type[Any], data: Mapping[str, Any], where: str = "") -> Any:
    """Build the dataclass `cls` from plain data; unknown keys are errors naming valid keys."""
    hints = get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    unknown = [k for k in data if k not in names]
    if unknown:
        label = where or cls.__name__
        raise TrainingConfigError(f"unknown key(s) {unknown} in {label}; valid keys: {names}")
    kwargs = {}
    for name in names:
        if name in data:
            kwargs[name] = _coerce(hints[name], data[name], f"{where}.{name}" if where else name)
    try:
        return cls(**kwargs)
    except TypeError as err:
        missing = [
            f.name
            for f in dataclasses.fields(cls)
            if f.name not in data
            and f.default is dataclasses.MISSING
            and f.default_factory is dataclasses.MISSING
        ]
        raise TrainingConfigError(f"missing key(s) {missing} in {where or cls.__name__}") from err


def dump_yaml(obj: Any, path: Path, header: str = "", omit: bool = True) -> None:
    """Write a config dataclass as YAML (with an optional `# ` comment header); `omit`
    as in `to_dict` (False writes every field, defaults included)."""
    text = yaml.safe_dump(to_dict(obj, omit), sort_keys=False, default_flow_style=None)
    comment = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines())
    path.write_text(comment + text, encoding="utf-8")


def load_yaml(cls: type[Any], path: Path) -> Any:
    """Read a config dataclass from YAML; unknown keys are errors."""
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise TrainingConfigError(f"config file {path} does not exist") from err
    if not isinstance(data, Mapping):
        raise TrainingConfigError(f"{path} must hold a mapping, got {type(data).__name__}")
    return from_dict(cls, data, where=str(path.name))


FREE_MAPPINGS: tuple[str, ...] = ("env_overrides", "rta_params")
"""Run config fields whose keys are the env's or the filter's parameters: a dotted override
may add a key below them (`env_overrides.max_steps`); the env or filter checks the names
and lists the valid ones when the run is built."""


def apply_overrides(config: Any, overrides: Mapping[str, Any]) -> Any:
    """Return `config` with dotted-key overrides (`{"ppo.n_steps": 64}`) applied and checked.

    Keys below `FREE_MAPPINGS` are the env's or filter's parameters, checked when the run is
    built (`env_overrides.max_steps=100`)."""
    if not overrides:
        return config
    data = to_dict(config, omit=False)
    for key, value in overrides.items():
        parts = key.split(".")
        node = data
        for depth, part in enumerate(parts):
            prefix = ".".join(parts[:depth]) or "the run config"
            if not isinstance(node, dict):
                raise TrainingConfigError(
                    f"cannot override {key!r}: {prefix} is {node!r}, not a section"
                )
            if part not in node and depth > 0 and parts[0] in FREE_MAPPINGS:
                node[part] = {} if depth < len(parts) - 1 else None  # checked where used
            if part not in node:
                raise TrainingConfigError(
                    f"unknown key {part!r} in override {key!r}; valid keys of {prefix}: "
                    f"{list(node)}"
                )
            if depth == len(parts) - 1:
                node[part] = value
            else:
                node = node[part]
    return from_dict(type(config), data)
