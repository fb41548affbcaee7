"""Stage configs: frozen dataclasses loaded from TOML and flags, with misspelt keys refused."""

from __future__ import annotations

import dataclasses
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from recon.errors import FormatError, InputError

C = TypeVar("C")


def config_from_mapping(cls: type[C], values: Mapping[str, Any], *, source: Path | None) -> C:
    """Build config ``cls`` from ``values``, refusing unknown keys and values of the wrong type."""
    fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for key, value in values.items():
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise FormatError(source, f"unknown key; {cls.__name__} knows: {known}", key=key)
        kwargs[key] = _coerce(value, hints[key], source, key)
    try:
        return cls(**kwargs)
    except FormatError:
        raise
    except InputError as exc:  # a value the config's own checks refuse: name the file too
        if exc.path is not None or source is None:
            raise
        raise FormatError(source, exc.detail, key=exc.key) from None


def read_toml_table(path: str | Path, section: str) -> dict[str, Any]:
    """Return ``[section]`` of the TOML file at ``path`` ({} when it has none)."""
    table = _load_toml(Path(path)).get(section, {})
    if not isinstance(table, dict):
        raise FormatError(path, "expected a table", key=section)
    return table


def check_toml_tables(path: str | Path, known: Iterable[str]) -> None:
    """Refuse a TOML file with a table not in ``known`` (a misspelt table is not ignored)."""
    names = sorted(known)
    for name in _load_toml(Path(path)):
        if name not in names:
            raise FormatError(path, f"unknown table; expected one of {', '.join(names)}", key=name)


def _load_toml(path: Path) -> dict[str, Any]:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FormatError(path, "file does not exist") from None
    except OSError as exc:
        raise FormatError(path, f"cannot be read: {exc.strerror or exc}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FormatError(path, f"not valid TOML: {exc}") from None


def config_from_toml(cls: type[C], path: str | Path | None, *, section: str) -> C:
    """Load ``[section]`` of the TOML file at ``path`` into ``cls`` (defaults when path is None)."""
    if path is None:
        return cls()
    return config_from_mapping(cls, read_toml_table(path, section), source=Path(path))


def with_overrides(config: C, overrides: Mapping[str, Any]) -> C:
    """Return ``config`` with the non-None ``overrides`` (from CLI flags) applied."""
    given = {k: v for k, v in overrides.items() if v is not None}
    if not given:
        return config
    merged = {**dataclasses.asdict(config), **given}  # type: ignore[call-overload]
    return config_from_mapping(type(config), merged, source=None)


def config_to_dict(config: Any) -> dict[str, Any]:
    """Return the config as a plain dict, for writing beside the artifacts it produced."""
    return dataclasses.asdict(config)


def _coerce(value: Any, hint: Any, source: Path | None, key: str) -> Any:
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _coerce(value, inner[0], source, key)
        for option in inner:
            try:
                return _coerce(value, option, source, key)
            except FormatError:
                continue
        want = " or ".join(_describe(option) for option in inner)
        raise FormatError(source, f"expected {want}, got {value!r}", key=key)
    if hint is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if hint is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if hint is bool and isinstance(value, bool):
        return value
    if hint is str and isinstance(value, str):
        return value
    if typing.get_origin(hint) is typing.Literal and value in args:
        return value
    if origin is tuple and isinstance(value, list | tuple):
        return tuple(value)
    if hint not in (float, int, bool, str) and origin not in (typing.Literal, tuple):
        return value
    raise FormatError(source, f"expected {_describe(hint)}, got {value!r}", key=key)


def _describe(hint: Any) -> str:
    if typing.get_origin(hint) is typing.Literal:
        return " or ".join(map(repr, typing.get_args(hint)))
    return getattr(hint, "__name__", str(hint))
