"""Read and write the workbench's JSON files with validation that names file and key."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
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
    value = require(doc, "format", path)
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


def require(doc: Mapping[str, Any], key: str, path: Path, *, prefix: str = "") -> Any:
    """Return ``doc[key]``, raising `FormatError` naming ``prefix + key`` when it is missing."""
    if not isinstance(doc, Mapping):
        raise FormatError(path, f"expected an object, got {_kind(doc)}", key=prefix.rstrip("."))
    if key not in doc:
        raise FormatError(path, "missing", key=prefix + key)
    return doc[key]


def as_array(value: Any, shape: tuple[int | None, ...], path: Path, key: str) -> np.ndarray:
    """Convert ``value`` to a finite float64 array of ``shape`` (None: any length)."""
    want = "x".join("N" if n is None else str(n) for n in shape)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        raise FormatError(path, f"expected a {want} array of numbers", key=key) from None
    if raw.size and raw.dtype.kind not in "iuf":  # strings, booleans and mixed objects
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


def as_number(value: Any, path: Path, key: str) -> float:
    """Convert ``value`` to a finite float, raising `FormatError` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise FormatError(path, f"expected a finite number, got {value!r}", key=key)
    return float(value)


def as_bool_or_none(value: Any, path: Path, key: str) -> bool | None:
    """Check ``value`` is true, false or null."""
    if value is not None and not isinstance(value, bool):
        raise FormatError(path, f"expected true, false or null, got {value!r}", key=key)
    return value


def as_str(value: Any, path: Path, key: str) -> str:
    """Check ``value`` is a string."""
    if not isinstance(value, str):
        raise FormatError(path, f"expected a string, got {_kind(value)}", key=key)
    return value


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
