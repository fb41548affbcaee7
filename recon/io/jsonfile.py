"""Read and write the workbench's JSON files with validation that names file and key."""

from __future__ import annotations

import builtins
import json
import math
import os
import re
from collections.abc import Collection, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from recon.errors import FormatError
from recon.io.atomic import write_bytes_atomically


def load_json(path: str | Path) -> dict[str, Any]:
    """Load a JSON object from ``path``, raising `FormatError` for a missing or bad file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError(path, "file does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(path, f"cannot be read as UTF-8 text: {exc}") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(path, f"not valid JSON: {exc.msg} at line {exc.lineno}") from None
    if not isinstance(doc, dict):
        raise FormatError(path, f"expected a JSON object at the top level, got {_kind(doc)}")
    return doc


def write_json(path: str | Path, doc: Mapping[str, Any]) -> Path:
    """Write ``doc`` to ``path`` atomically, so a killed run never leaves half a file."""
    text = json.dumps(_plain(doc), indent=2, allow_nan=False) + "\n"
    return write_bytes_atomically(path, text.encode("utf-8"))


def check_format(doc: Mapping[str, Any], name: str, major: int, path: Path) -> int:
    """Check ``doc['format']`` is ``name/<major>[.minor]``; return the minor version."""
    if "format" not in doc:
        raise FormatError(path, "missing", key="format")
    value = doc["format"]
    if not isinstance(value, str) or "/" not in value:
        raise FormatError(path, f"expected '{name}/{major}', got {value!r}", key="format")
    got_name, _, version = value.partition("/")
    if got_name != name:
        raise FormatError(path, f"expected a '{name}' file, got {value!r}", key="format")
    got_major, _, minor = version.partition(".")
    if got_major != str(major):
        raise FormatError(
            path, f"unknown major version {version!r}; this reader knows {major}", key="format"
        )
    return int(minor) if minor.isdigit() else 0


def _as_array(value: Any, shape: tuple[int | None, ...], path: Path, key: str) -> np.ndarray:
    """Convert ``value`` to a finite float64 array of ``shape`` (None: any length)."""
    want = "x".join("N" if n is None else str(n) for n in shape)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        raise FormatError(path, f"expected a {want} array of numbers", key=key) from None
    if _has_bool(value):  # NumPy would silently read true among numbers as 1
        raise FormatError(path, f"expected a {want} array of numbers, got a boolean", key=key)
    if raw.size and raw.dtype.kind not in "iuf":  # strings and mixed objects
        raise FormatError(path, f"expected a {want} array of numbers", key=key)
    array = raw.astype(np.float64)
    if array.ndim != len(shape) or any(
        n is not None and n != got for n, got in zip(shape, array.shape, strict=False)
    ):
        got = "x".join(map(str, array.shape)) or "a scalar"
        raise FormatError(path, f"expected a {want} array of numbers, got {got}", key=key)
    if not np.all(np.isfinite(array)):
        raise FormatError(path, "contains non-finite numbers", key=key)
    return array


def _as_number(value: Any, path: Path, key: str) -> float:
    """Convert ``value`` to a finite float, raising `FormatError` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise FormatError(path, f"expected a finite number, got {value!r}", key=key)
    return float(value)


def _as_bool_or_none(value: Any, path: Path, key: str) -> bool | None:
    """Check ``value`` is true, false or null."""
    if value is not None and not isinstance(value, bool):
        raise FormatError(path, f"expected true, false or null, got {value!r}", key=key)
    return value


def _as_str(value: Any, path: Path, key: str) -> str:
    """Check ``value`` is a string."""
    if not isinstance(value, str):
        raise FormatError(path, f"expected a string, got {_kind(value)}", key=key)
    return value


class Doc:
    """A cursor on one JSON object of a file: typed, range-checked reads of its keys.

    Every error is a `FormatError` naming the file and the key's full path from the top of the
    file (``bonds[2].images.C1``), so readers state each key once. Booleans are never numbers.
    """

    def __init__(self, value: Any, path: Path, key: builtins.str = "") -> None:
        if not isinstance(value, Mapping):
            raise FormatError(path, f"expected an object, got {_kind(value)}", key=key or None)
        self.value: Mapping[builtins.str, Any] = value
        self.path = path
        self.key = key

    @classmethod
    def load(cls, path: builtins.str | Path, name: builtins.str, major: int) -> Doc:
        """Load ``path`` and check its ``format`` is ``name/<major>[.minor]``."""
        path = Path(path)
        doc = load_json(path)
        check_format(doc, name, major, path)
        return cls(doc, path)

    @property
    def folder(self) -> Path:
        """The folder holding the file, which its relative paths are resolved against."""
        return self.path.parent

    def at(self, key: builtins.str | int) -> builtins.str:
        """The full key path of ``key`` (a name, or an index of this cursor's array)."""
        if isinstance(key, int):
            return f"{self.key}[{key}]"
        return f"{self.key}.{key}" if self.key else key

    def error(self, message: builtins.str, key: builtins.str | None = None) -> FormatError:
        """A `FormatError` at ``key`` (this object itself when None)."""
        where = self.at(key) if key is not None else self.key or None
        return FormatError(self.path, message, key=where)

    def has(self, key: builtins.str) -> builtins.bool:
        """Whether ``key`` is present and not null (how optional keys are absent)."""
        return self.value.get(key) is not None

    def get(self, key: builtins.str) -> Any:
        """The raw value of ``key``, which must be present."""
        if key not in self.value:
            raise self.error("missing", key)
        return self.value[key]

    def extra(self, known: Collection[builtins.str]) -> dict[builtins.str, Any]:
        """The keys this reader does not know, kept so a rewrite loses nothing."""
        return {k: v for k, v in self.value.items() if k not in known}

    def sub(self, key: builtins.str) -> Doc:
        """The object at ``key``."""
        return Doc(self.get(key), self.path, self.at(key))

    def items(self) -> Iterator[tuple[builtins.str, Doc]]:
        """(name, object) for each key of this object, whose values must all be objects."""
        for name, value in self.value.items():
            yield name, Doc(value, self.path, self.at(name))

    def names(
        self, choices: Collection[builtins.str], *, what: builtins.str = "key"
    ) -> tuple[builtins.str, ...]:
        """This object's keys, each one of ``choices``; an unknown one is an error."""
        for name in self.value:
            if name not in choices:
                raise self.error(f"unknown {what}; expected one of {tuple(choices)}", name)
        return tuple(self.value)

    def list(self, key: builtins.str, *, length: int | None = None) -> builtins.list[Any]:
        """The array at ``key`` (of ``length`` items when given)."""
        value = self.get(key)
        if not isinstance(value, builtins.list):
            raise self.error(f"expected an array, got {_kind(value)}", key)
        if length is not None and len(value) != length:
            raise self.error(f"expected an array of {length} items, got {len(value)}", key)
        return value

    def docs(self, key: builtins.str) -> builtins.list[Doc]:
        """The array of objects at ``key``, each as a cursor (``key[i]``)."""
        at = self.at(key)
        return [Doc(v, self.path, f"{at}[{i}]") for i, v in enumerate(self.list(key))]

    def str(
        self,
        key: builtins.str,
        *,
        choices: Collection[builtins.str] | None = None,
        pattern: re.Pattern[builtins.str] | None = None,
    ) -> builtins.str:
        """The string at ``key``, one of ``choices`` or matching ``pattern`` when given."""
        value = self.get(key)
        if not isinstance(value, builtins.str):
            raise self.error(f"expected a string, got {_kind(value)}", key)
        if choices is not None and value not in choices:
            raise self.error(f"expected one of {tuple(choices)}, got {value!r}", key)
        if pattern is not None and not pattern.fullmatch(value):
            raise self.error(f"{value!r} does not match {pattern.pattern}", key)
        return value

    def bool(self, key: builtins.str) -> builtins.bool:
        """The boolean at ``key``."""
        value = self.get(key)
        if not isinstance(value, builtins.bool):
            raise self.error(f"expected true or false, got {_kind(value)}", key)
        return value

    def bool_or_none(self, key: builtins.str) -> builtins.bool | None:
        """The boolean or null at ``key`` (which must be present)."""
        return _as_bool_or_none(self.get(key), self.path, self.at(key))

    def number(
        self,
        key: builtins.str,
        *,
        min: float | None = None,
        max: float | None = None,
        above: float | None = None,
    ) -> float:
        """The finite number at ``key``, within ``[min, max]`` and greater than ``above``."""
        value = _as_number(self.get(key), self.path, self.at(key))
        _check_range(self, key, value, min, max, above)
        return value

    def integer(self, key: builtins.str, *, min: int | None = None, max: int | None = None) -> int:
        """The whole number at ``key`` (``2`` or ``2.0``), within ``[min, max]``."""
        value = _as_number(self.get(key), self.path, self.at(key))
        if value != round(value):
            raise self.error(f"expected a whole number, got {value!r}", key)
        _check_range(self, key, value, min, max, None)
        return int(value)

    def array(
        self,
        key: builtins.str,
        shape: tuple[int | None, ...],
        *,
        max_abs: float | None = None,
        min_len: int = 0,
    ) -> np.ndarray:
        """The finite float array of ``shape`` at ``key`` (None: any length, at least
        ``min_len``), with every magnitude at most ``max_abs`` when given."""
        value = self.get(key)
        array = _as_array(value, shape, self.path, self.at(key))
        if len(array) < min_len:
            raise self.error(f"expected at least {min_len} entries, got {len(array)}", key)
        if max_abs is not None and array.size and float(np.abs(array).max()) > max_abs:
            raise self.error(f"expected magnitudes of at most {max_abs:g}", key)
        return array

    def file(self, key: builtins.str) -> Path:
        """The existing file named at ``key``, relative to the file's folder."""
        return existing_file(self.folder, self.get(key), self.path, self.at(key))

    def files(self, key: builtins.str, *, length: int | None = None) -> tuple[Path, ...]:
        """The existing files named by the array of strings at ``key``."""
        at = self.at(key)
        names = self.list(key, length=length)
        return tuple(
            existing_file(self.folder, n, self.path, f"{at}[{i}]") for i, n in enumerate(names)
        )


def existing_file(folder: Path, name: Any, path: Path, key: str) -> Path:
    """The file ``name`` (the string at ``key`` of ``path``) in ``folder``, which must exist."""
    name = _as_str(name, path, key)
    target = folder / name
    if not target.is_file():
        raise FormatError(path, f"names a file that does not exist: {name}", key=key)
    return target


def relative_path(target: str | Path, folder: str | Path) -> str:
    """``target`` relative to ``folder`` with forward slashes, as files store their paths."""
    return Path(os.path.relpath(Path(target).resolve(), Path(folder).resolve())).as_posix()


def _check_range(
    doc: Doc, key: str, value: float, lo: float | None, hi: float | None, above: float | None
) -> None:
    if (
        (lo is not None and value < lo)
        or (hi is not None and value > hi)
        or (above is not None and value <= above)
    ):
        low = f"> {above:g}" if above is not None else (f">= {lo:g}" if lo is not None else "")
        high = f"<= {hi:g}" if hi is not None else ""
        raise doc.error(
            f"expected a number {' and '.join(b for b in (low, high) if b)}, got {value!r}", key
        )


def _has_bool(value: Any) -> bool:
    if isinstance(value, list):
        return any(_has_bool(v) for v in value)
    return isinstance(value, bool)


def _kind(value: Any) -> str:
    return {dict: "an object", list: "an array", str: "a string"}.get(type(value), repr(value))


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value
