"""params.yaml: the single source of stage parameters, read into typed dataclasses.

Each room declares its section as a frozen dataclass and registers it with `@section("name")`.
`load_section(name)` validates that section strictly: unknown keys, wrong types and values
outside a Literal raise `ParamsError` naming the dotted key and what would be accepted.
`validate_all()` checks every registered section (``ocra params check``).
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import os
import types
import typing
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

import yaml

T = TypeVar("T")
DEFAULT_PARAMS = Path("params.yaml")

# Modules that declare sections; imported by validate_all so every section is checked.
SECTION_MODULES: list[str] = [
    "pipeline.tasks",
    "pipeline.executor",
    "sim.config",
    "sim.tactile.config",
    "pipeline.depth.config",
    "pipeline.masks.config",
    "pipeline.clouds.config",
    "pipeline.registration.config",
    "pipeline.quality",
    "pipeline.tactile.config",
    "ocra_policy.config",
    "ocra_train.config",
    "ocra_train.lerobot_export",
    "deploy.config",
    "deploy.evaluation_params",
    "pipeline.calibration.config",
    "pipeline.recording.config",
]

_SECTIONS: dict[str, type] = {}


class ParamsError(ValueError):
    """params.yaml is malformed; the message names the file, the dotted key and the fix."""


def section(name: str):
    """Register a dataclass as the schema of params.yaml section `name`."""

    def deco(cls: type[T]) -> type[T]:
        if not dataclasses.is_dataclass(cls):
            raise TypeError(f"@section({name!r}) needs a dataclass")
        _SECTIONS[name] = cls
        cls.__params_section__ = name  # type: ignore[attr-defined]
        return cls

    return deco


def register_section_type(name: str, tp: Any) -> None:
    """Register a non-dataclass schema for a section, e.g. dict[str, TaskSpec]."""
    _SECTIONS[name] = tp


def params_path(path: str | os.PathLike | None = None) -> Path:
    return Path(path or os.environ.get("OCRA_PARAMS", DEFAULT_PARAMS))


# libyaml's parser where PyYAML has it: ~9x faster on params.yaml than the pure-Python one, which
# cost a closed-loop trial ~0.5 s (it reads its sections ~8 times); the same documents either way
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
_PARSED: dict[tuple[str, str], dict[str, Any]] = {}  # (file, its text) -> parsed: re-read, never stale
_PARSED_MAX = 8


def read_params(path: str | os.PathLike | None = None) -> dict[str, Any]:
    """params.yaml as a dict (a fresh copy: callers may change it). The file is read every call
    and parsed once per distinct text, so an edited file is never served from before the edit."""
    p = params_path(path)
    if not p.is_file():
        raise ParamsError(f"{p}: params file not found (run from the repository root or set OCRA_PARAMS)")
    text = p.read_text()
    key = (str(p.resolve()), text)
    data = _PARSED.get(key)
    if data is None:
        try:
            data = yaml.load(text, Loader=_YAML_LOADER) or {}
        except yaml.YAMLError as e:
            raise ParamsError(f"{p}: not valid YAML ({e})") from None
        if not isinstance(data, dict):
            raise ParamsError(f"{p}: expected a mapping of sections at the top level")
        if len(_PARSED) >= _PARSED_MAX:
            _PARSED.pop(next(iter(_PARSED)))
        _PARSED[key] = data
    return copy.deepcopy(data)


def from_dict(cls: type[T], data: Any, where: str) -> T:
    """Build dataclass `cls` from a mapping, checking every key and type."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ParamsError(f"{where}: expected a mapping, got {type(data).__name__}")
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ParamsError(
            f"{where}: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(fields))}"
        )
    kwargs = {}
    for name, f in fields.items():
        if name in data:
            kwargs[name] = _coerce(hints[name], data[name], f"{where}.{name}")
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise ParamsError(f"{where}: missing required key '{name}'")
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as e:
        raise ParamsError(f"{where}: {e}") from None


def _coerce(tp: Any, value: Any, where: str) -> Any:
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin is Literal:
        allowed = get_args(tp)
        if value not in allowed:
            raise ParamsError(f"{where}: {value!r} is not one of {' | '.join(map(str, allowed))}")
        return value
    if origin in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(a, value, where)
            except ParamsError as e:
                errors.append(str(e))
        raise ParamsError(errors[0] if len(errors) == 1 else f"{where}: {value!r} fits none of {tp}")
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, where)
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ParamsError(f"{where}: expected a list, got {value!r}")
        args = get_args(tp)
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ParamsError(f"{where}: expected {len(args)} values, got {len(value)}")
            return tuple(_coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        inner = args[0] if args else Any
        items = [_coerce(inner, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ParamsError(f"{where}: expected a mapping, got {value!r}")
        _, vt = get_args(tp) or (str, Any)
        return {str(k): _coerce(vt, v, f"{where}.{k}") for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ParamsError(f"{where}: expected true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamsError(f"{where}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamsError(f"{where}: expected a number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ParamsError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def _import_sections() -> None:
    for mod in SECTION_MODULES:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as e:
            # a room not installed in this checkout declares no section; other import errors are bugs
            if not (e.name and mod.startswith(e.name)):
                raise


def load_section(name: str, path: str | os.PathLike | None = None, overrides: dict | None = None):
    """Validated dataclass for section `name`; `overrides` are dotted keys (like `dvc exp -S`)."""
    if name not in _SECTIONS:
        _import_sections()
    if name not in _SECTIONS:
        raise ParamsError(f"no params section '{name}' is registered")
    data = read_params(path).get(name)
    if overrides:
        data = apply_overrides({name: data or {}}, overrides)[name]
    return _coerce(_SECTIONS[name], data if data is not None else {}, f"{params_path(path)}: {name}")


def apply_overrides(data: dict, overrides: dict[str, Any]) -> dict:
    """Set dotted keys (`depth.backend=sensor`) in a nested dict copy."""
    out = copy.deepcopy(data)
    for dotted, value in overrides.items():
        node = out
        *parents, leaf = dotted.split(".")
        for k in parents:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ParamsError(f"override {dotted}: '{k}' is not a section")
        node[leaf] = value
    return out


def validate_all(path: str | os.PathLike | None = None) -> list[str]:
    """Validate every registered section present in params.yaml; returns the sections checked."""
    _import_sections()
    data = read_params(path)
    unknown = sorted(set(data) - set(_SECTIONS) - {"vars"})
    if unknown:
        raise ParamsError(
            f"{params_path(path)}: unknown section(s) {', '.join(unknown)}; "
            f"known: {', '.join(sorted(_SECTIONS))}"
        )
    for name, tp in _SECTIONS.items():
        value = data.get(name)
        _coerce(tp, value if value is not None else {}, f"{params_path(path)}: {name}")
    return sorted(_SECTIONS)


def as_dict(cfg: Any) -> dict:
    return dataclasses.asdict(cfg)


def registered_sections() -> dict[str, Any]:
    """Section name -> schema type, for every section registered so far."""
    return dict(_SECTIONS)
