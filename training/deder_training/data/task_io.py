"""``Task`` <-> JSON, so D_exp and the evaluation categories can be saved, hashed and reloaded exactly."""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path

from deder_msgs_py.hashing import sha256_file

from deder_training.sim.task import Goal, ObjectSpec, Task

_OBJECT_FIELDS = {f.name for f in fields(ObjectSpec)}


def _jsonable(value):
    """Tuples become lists and sets sorted lists (recursively); anything else JSON cannot hold is dropped."""
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, dict):
        return {str(k): v for k, v in ((k, _jsonable(v)) for k, v in value.items()) if v is not _DROP}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted((_jsonable(v) for v in value), key=json.dumps)
    return _DROP


_DROP = object()


def task_to_dict(task: Task) -> dict:
    """A JSON-ready dict of ``task``: every field; ``extra``'s sets and tuples become lists."""
    data = asdict(task)
    data["extra"] = _jsonable(task.extra)
    return data


def task_from_dict(data: dict) -> Task:
    """Rebuild a ``Task`` written by :func:`task_to_dict`.

    Raises:
        ValueError: a missing key or a field the current ``Task`` does not know.
    """
    try:
        # JSON has no tuples: list-valued ObjectSpec fields (``also_in``) come back as tuples (hashable).
        objects = tuple(ObjectSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in o.items()
                                      if k in _OBJECT_FIELDS}) for o in data["objects"])
        return Task(
            task_id=data["task_id"], source=data["source"], scene=data["scene"], goal=Goal(**data["goal"]),
            description=data["description"], objects=objects, annotations=tuple(data.get("annotations", ())),
            expert_plan=tuple(data.get("expert_plan", ())), extra=dict(data.get("extra", {})),
        )
    except (KeyError, TypeError) as exc:
        raise ValueError(f"not a serialised Task ({exc}); expected the keys task_to_dict writes") from exc


def write_tasks(path: Path, tasks: list[Task]) -> str:
    """Write one task per line; returns the sha256 of the file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", encoding="utf-8") as fh:
        for task in tasks:
            fh.write(json.dumps(task_to_dict(task), sort_keys=True) + "\n")
    return sha256_file(path)


def read_tasks(path: Path) -> list[Task]:
    """Read a file written by :func:`write_tasks`; raises ValueError naming the bad line."""
    tasks = []
    for i, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            tasks.append(task_from_dict(json.loads(line)))
        except (json.JSONDecodeError, ValueError) as exc:
            raise ValueError(f"{path}:{i}: {exc}") from exc
    return tasks


