"""Reading D_exp rows (validated, bad lines reported rather than raised) and writing D_Rtn files atomically."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

REQUIRED_KEYS: dict[str, type | tuple[type, ...]] = {
    "task_id": str,
    "episode": int,
    "step": int,
    "task": str,
    "observation": str,
    "plan": str,
    "history": list,
}


def transition_id(row: dict[str, Any]) -> str:
    """``task_id/episode/step``: one transition's identity in D_exp and D_Rtn."""
    return f"{row['task_id']}/{row['episode']}/{row['step']}"


def validate_row(row: Any, need_oracle: bool) -> str:
    """The reason a D_exp row is unusable, or "" when it is fine."""
    if not isinstance(row, dict):
        return f"row is {type(row).__name__}, expected a JSON object"
    for key, kind in REQUIRED_KEYS.items():
        if key not in row:
            return f"missing key {key!r}"
        if not isinstance(row[key], kind) or (kind is int and isinstance(row[key], bool)):
            return f"key {key!r} is {type(row[key]).__name__}, expected {getattr(kind, '__name__', kind)}"
    if not row["plan"].strip():
        return "empty plan"
    if need_oracle and not isinstance(row.get("oracle"), dict):
        return "missing 'oracle' dict (the oracle teacher needs it)"
    return ""


def read_expert_rows(path: str | Path, need_oracle: bool) -> Iterator[tuple[int, dict[str, Any] | None, str]]:
    """Yield ``(line_number, row, "")`` per good line and ``(line_number, None, reason)`` per bad one."""
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as err:
                yield number, None, f"line {number}: invalid JSON ({err.msg})"
                continue
            reason = validate_row(row, need_oracle)
            yield (number, None, f"line {number}: {reason}") if reason else (number, row, "")


class JsonlWriter:
    """Appends rows to ``<name>.partial`` (flushed per row) and renames it into place on ``commit``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.partial = path.with_name(path.name + ".partial")
        self._file = open(self.partial, "w", encoding="utf-8")
        self.count = 0

    def write(self, row: dict[str, Any]) -> None:
        """Append one row."""
        self._file.write(json.dumps(row, ensure_ascii=False, sort_keys=True) + "\n")
        self._file.flush()
        self.count += 1

    def commit(self) -> Path:
        """Close and atomically move the finished file into place."""
        self._file.close()
        os.replace(self.partial, self.path)
        return self.path

    def abort(self) -> None:
        """Close, leaving the partial file for inspection (the call cache holds the real progress)."""
        if not self._file.closed:
            self._file.close()


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write JSON atomically (temp file + rename), so a crash never leaves half a manifest."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True, ensure_ascii=False, default=str) + "\n")
    os.replace(tmp, path)
