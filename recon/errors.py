"""Exceptions raised on bad input: each names the file, the key and what was expected."""

from __future__ import annotations

from pathlib import Path


class InputError(Exception):
    """Bad user input: a file that cannot be used as it is."""

    def __init__(self, path: str | Path | None, message: str, *, key: str | None = None) -> None:
        self.path = None if path is None else Path(path)
        self.key = key
        self.detail = message
        where = "" if path is None else f"{Path(path).name}: "
        at = "" if key is None else f"key '{key}': "
        super().__init__(f"{where}{at}{message}" + (f" ({path})" if path is not None else ""))


class FormatError(InputError):
    """A JSON or TOML file that does not follow its documented format (docs/formats.md)."""


class ImageError(InputError):
    """An image that is missing, unreadable, truncated or of the wrong size."""
