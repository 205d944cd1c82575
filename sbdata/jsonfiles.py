"""JSON files that name themselves when they are broken, and writes that never leave half a file."""

from __future__ import annotations

import json
import os
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO


class CorruptFileError(ValueError):
    """A JSON or JSON-lines file that cannot be read; the message names the file and what it holds."""


def read_json(path: str | Path, what: str):
    """The JSON value in `path` (`what` says what the file is, for the error message)."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CorruptFileError(f"cannot read the {what} file {path}: {exc}; delete or restore it") from exc


def read_jsonl(path: str | Path, what: str) -> list:
    """One JSON value per non-empty line of `path`; the error names the file and the line."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise CorruptFileError(f"cannot read the {what} file {path}: {exc}") from exc
    out = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except ValueError as exc:
            raise CorruptFileError(f"the {what} file {path} is corrupt at line {number}: {exc}") from exc
    return out


def write_atomic(path: str | Path, write: Callable[[BinaryIO], object]) -> None:
    """Call `write` on a temporary file in `path`'s folder, then rename it to `path`: an interrupted or
    failed write leaves `path` as it was (e.g. `write_atomic(p, lambda f: np.savez(f, x=x))`)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "wb") as f:
            write(f)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write `text` to `path` through a temporary file in the same folder and a rename."""
    write_atomic(path, lambda f: f.write(text.encode()))


def write_json(path: str | Path, value, sort_keys: bool = True) -> None:
    """`value` as indented JSON in `path`, atomically."""
    write_text_atomic(path, json.dumps(value, indent=2, sort_keys=sort_keys) + "\n")


def directory_problem(path: str | Path) -> str | None:
    """Why `path` cannot be (or become) a directory: it, or a folder above it, is a file. None if it can."""
    for p in (Path(path), *Path(path).parents):
        if p.exists():
            return None if p.is_dir() else f"{p} is a file, not a directory"
    return None
