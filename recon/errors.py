"""Exceptions raised on bad input: each names the file, the key and what was expected."""

from __future__ import annotations

from pathlib import Path
from typing import Any


class InputError(Exception):
    """Bad user input: a file that cannot be used as it is."""

    def __init__(self, path: str | Path | None, message: str, *, key: str | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.key = key
        self.detail = message
        where = "" if path is None else f"{Path(path).name}: "
        at = "" if key is None else f"key '{key}': "
        super().__init__(f"{where}{at}{message}" + (f" ({path})" if path is not None else ""))

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickle (e.g. back from a worker process) by the constructor's own arguments.
        return _rebuild, (type(self), self.path, self.detail, self.key), self.__dict__


class FormatError(InputError):
    """A JSON or TOML file that does not follow its documented format (docs/formats.md)."""


class ImageError(InputError):
    """An image that is missing, unreadable, truncated or of the wrong size."""


class OutputError(InputError):
    """An output location that cannot be used: a file where a folder must go, read-only, full."""


def _rebuild(cls: type[InputError], path: Path | None, detail: str, key: str | None) -> InputError:
    return cls(path, detail, key=key)
