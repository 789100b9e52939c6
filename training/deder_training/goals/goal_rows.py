"""(instruction, goal slots) rows from ALFRED json_2.1.0 and ALFWorld json_2.1.1 splits.

Every ``traj_data.json`` under a split folder gives one row per human annotation
(``turk_annotations.anns[].task_desc``), its labels the trial's ``task_type`` and ``pddl_params``
(``deder_kg_node.goal_reader.SLOTS``). Rows come sorted by their key (``<task folder>/<trial>/<ann>``), so
a split reads the same on every machine; ``limit`` keeps a fixed pseudo-random subset (the rows whose key
hashes lowest), not the first task types in folder order.

Each row also carries the room's types (``room_types``: the receptacles ALFWorld's first observation lists
and the objects placed in the trial's scene, from the alfworld wheel's layouts), for the reader's doubt
(``deder_kg_node.goal_reader.settle``), which settles an unsure slot on what the room holds.

The held-out fold of a split is the trials whose folder name hashes into the lowest ``percent`` of 100
buckets (sha256): every annotation of a trial on the same side, the same trials on every run.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from deder_kg_node.goal_reader import KINDS, SLOTS, applies

TRAJ_FILE = "traj_data.json"


@dataclass(frozen=True)
class GoalRow:
    """One human annotation and the goal slots of its trial."""

    key: str
    """``<task folder>/<trial>/<annotation index>``, relative to the split"""
    trial: str
    """the trial folder name (the held-out fold is drawn over these)"""
    text: str
    slots: dict
    room: frozenset = frozenset()
    """the types the trial's room holds (``room_types``); empty where the scene is unknown"""

    def label(self, slot: str):
        return self.slots[slot]


def _hash(text: str) -> int:
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big")


def trial_slots(traj: dict) -> dict | None:
    """The goal slots of a trajectory's ``task_type`` and ``pddl_params`` (None for an unknown type or no
    object): the movable receptacle, lamp and receptacle only where the kind has them."""
    kind, params = traj.get("task_type"), traj.get("pddl_params") or {}
    if kind not in KINDS or not params.get("object_target"):
        return None
    out = {"kind": kind, "object": str(params["object_target"]), "sliced": bool(params.get("object_sliced"))}
    for slot, key in (("receptacle", "parent_target"), ("mrecep", "mrecep_target"), ("lamp", "toggle_target")):
        out[slot] = str(params.get(key) or "") if applies(kind, slot) else ""
    return {s: out[s] for s in SLOTS}


def room_types(traj: dict) -> frozenset:
    """The types a trial's room holds: its scene's receptacles and objects (``-openable.json`` and
    ``-objects.json`` of ``scene.floor_plan`` in the alfworld wheel) and the objects the trial places
    (``scene.object_poses``); empty for a scene the wheel does not have."""
    from deder_training.sim.scenes import default_catalog

    scene = traj.get("scene") or {}
    try:
        info = default_catalog().scene(str(scene.get("floor_plan")))
    except KeyError:
        return frozenset()
    placed = {str(o.get("objectName", "")).split("_")[0] for o in scene.get("object_poses") or []}
    return frozenset({r.object_type for r in info.receptacles} | set(info.object_types) | placed) - {""}


def read_split(split: str | Path, limit: int = 0) -> list[GoalRow]:
    """Every annotation row of the split folder ``split`` (``limit`` > 0: that many, a fixed subset).

    Raises:
        ValueError: ``split`` is not a folder, or holds no trajectory with an annotation.
    """
    root = Path(split)
    if not root.is_dir():
        raise ValueError(f"split {root}: no such folder")
    rows = []
    for path in sorted(root.rglob(TRAJ_FILE)):
        try:
            traj = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"{path}: cannot read it as JSON ({err})") from err
        slots = trial_slots(traj) if isinstance(traj, dict) else None
        if slots is None:
            continue
        rel = path.parent.relative_to(root).as_posix()
        anns = (traj.get("turk_annotations") or {}).get("anns") or []
        room = room_types(traj) if anns else frozenset()
        for i, ann in enumerate(anns):
            text = " ".join(str(ann.get("task_desc") or "").split())
            if text:
                rows.append(GoalRow(f"{rel}/{i}", path.parent.name, text, slots, room))
    if not rows:
        raise ValueError(f"split {root}: no {TRAJ_FILE} with an annotated ALFRED goal under it")
    if 0 < limit < len(rows):
        keep = set(sorted(range(len(rows)), key=lambda i: (_hash(rows[i].key), rows[i].key))[:limit])
        rows = [r for i, r in enumerate(rows) if i in keep]
    return rows


def held_out(row: GoalRow, percent: int = 10) -> bool:
    """Whether ``row``'s trial is in the held-out ``percent`` % of trials."""
    return _hash(row.trial) % 100 < percent


def split_fold(rows: list[GoalRow], percent: int = 10) -> tuple[list[GoalRow], list[GoalRow]]:
    """(train, held-out) rows: the held-out fold is ``percent`` % of the trials (``held_out``)."""
    return [r for r in rows if not held_out(r, percent)], [r for r in rows if held_out(r, percent)]


def data_hash(rows: list[GoalRow]) -> str:
    """sha256 over the rows' keys, texts and labels, in order."""
    digest = hashlib.sha256()
    for row in rows:
        digest.update(json.dumps([row.key, row.text, row.slots], sort_keys=True).encode() + b"\n")
    return digest.hexdigest()
