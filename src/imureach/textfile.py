"""Reading a user's text file (JSON, JSON lines, CSV): bytes that are not UTF-8 raise a project
error naming the file and the fix, not a bare UnicodeDecodeError."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from imureach.errors import ImureachError, InputError


def read_text(path: str | Path, fix: str, error: type[ImureachError] = InputError) -> str:
    """The file's text, UTF-8; ``fix`` says what to do when it is not (e.g. "restore it from a copy")."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as problem:
        raise error(f"{path}: not UTF-8 text (byte {problem.start} cannot be read); {fix}") from None


def read_json(path: str | Path, fix: str, error: type[ImureachError] = InputError) -> Any:
    """The file's JSON value; text that is not UTF-8 or not JSON (or nested past Python's stack)
    raises ``error`` naming the file and ``fix``."""
    text = read_text(path, fix, error)
    try:
        return json.loads(text)
    except json.JSONDecodeError as problem:
        raise error(f"{path}: not valid JSON ({problem}); {fix}") from None
    except RecursionError:
        raise error(f"{path}: JSON nested too deeply; {fix}") from None
