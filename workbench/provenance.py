"""What a stage's artifact was made from, so a stale artifact is redone and a current one kept.

A provenance block (the ``provenance`` key of each artifact, docs/formats.md) names the stage,
every input file by resolved path, size and modification time, the stage's parameters, and the
code version (a digest of the workbench's Python sources). An artifact whose block equals the
one the current inputs, parameters and code give is current; anything else is redone.

Files are told apart by size and modification time rather than by content hash: hashing every
full-resolution image before each run would cost about as much as decoding them. A file
rewritten with the same bytes therefore counts as changed (its artifact is redone, never
wrongly kept).
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
from collections.abc import Iterable, Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

from recon.errors import InputError

KEY = "provenance"
"""The key holding the provenance block in every artifact."""


def file_stamp(path: str | Path) -> dict[str, Any]:
    """Identify a file by its resolved path, size in bytes and modification time in ns."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError as exc:
        raise InputError(path, f"cannot be read: {exc.strerror}") from None
    return {"path": str(path.resolve()), "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}


@lru_cache(maxsize=1)
def code_version() -> str:
    """A digest of the sources of ``recon``, ``grasp`` and ``workbench`` (what makes results)."""
    digest = hashlib.sha256()
    for package in ("recon", "grasp", "workbench"):
        spec = importlib.util.find_spec(package)
        assert spec is not None and spec.origin is not None  # this very package imports them
        root = Path(spec.origin).parent
        for source in sorted(root.rglob("*.py")):
            digest.update(source.relative_to(root.parent).as_posix().encode())
            digest.update(source.read_bytes())
    return "sha256:" + digest.hexdigest()[:20]


def file_set_stamp(paths: Iterable[str | Path]) -> dict[str, Any]:
    """Identify many files at once (e.g. a calibration sequence's images) by one digest."""
    stamps = [file_stamp(path) for path in paths]
    text = json.dumps(stamps, sort_keys=True).encode()
    return {"files": len(stamps), "stamps_sha256": hashlib.sha256(text).hexdigest()}


def provenance(
    stage: str,
    inputs: Mapping[str, str | Path],
    params: Mapping[str, Any],
    *,
    file_sets: Mapping[str, Iterable[str | Path]] | None = None,
) -> dict[str, Any]:
    """The provenance block of a ``stage`` artifact made from ``inputs`` with ``params``.

    ``file_sets`` adds groups of input files stamped together (`file_set_stamp`). The block
    is returned as it reads back from JSON, so it compares equal to a stored one.
    """
    stamped = {name: file_stamp(path) for name, path in inputs.items()}
    stamped |= {name: file_set_stamp(paths) for name, paths in (file_sets or {}).items()}
    block = {"stage": stage, "inputs": stamped, "params": dict(params), "code": code_version()}
    return json.loads(json.dumps(block, allow_nan=False))


def is_current(doc: Mapping[str, Any], block: Mapping[str, Any]) -> bool:
    """Whether an artifact's document ``doc`` was made exactly as ``block`` says."""
    return doc.get(KEY) == block


def stage_of(doc: Mapping[str, Any]) -> str | None:
    """The stage that made an artifact, or None for a file without a provenance block."""
    block = doc.get(KEY)
    stage = block.get("stage") if isinstance(block, dict) else None
    return stage if isinstance(stage, str) else None
