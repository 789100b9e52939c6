"""ALFRED ``traj_data.json`` -> ``Task``: goal, scene, human instructions, the expert plan in the paper's
Table A.6 grammar, and an initial placement reconstructed from ``scene.object_poses``.

ALFRED stores object *poses*, not parent receptacles, so placement is reconstructed: every pose goes to the
nearest compatible receptacle instance of the scene (by 3-D distance between the pose and the position
encoded in the receptacle id, ``Cabinet|+00.68|+00.50|-02.20``); objects the expert plan picks up go to
the receptacle type the plan names for them (``coordinateReceptacleObjectId``). Files may lack ``images``
and ``plan.low_actions``; neither is read.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from deder_training.sim.alfworld_games import TaskRejected
from deder_training.sim.naming import demangle_pddl_id, mangle_alfred_id
from deder_training.sim.procgen import describe_goal, scene_receptacles
from deder_training.sim.scenes import default_catalog
from deder_training.sim.task import TASK_TYPES, Goal, ObjectSpec, Task

_STATE_RECEPTACLE = {"HeatObject": "Microwave", "CoolObject": "Fridge", "CleanObject": "SinkBasin"}
Xyz = tuple[float, float, float]


def _position(alfred_id: str) -> Xyz | None:
    """The x, y, z encoded in an ALFRED object id, or None when the id carries no position."""
    parts = alfred_id.split("|")
    try:
        return float(parts[1]), float(parts[2]), float(parts[3])
    except (IndexError, ValueError):
        return None


def _pose_id(pose: dict) -> tuple[str, Xyz]:
    """An ALFRED-style object id for an ``object_poses`` entry (type and position, 2 decimals)."""
    obj_type = pose["objectName"].split("_")[0]
    p = pose["position"]
    xyz = (float(p["x"]), float(p["y"]), float(p["z"]))
    return f"{obj_type}|{xyz[0]:+06.2f}|{xyz[1]:+06.2f}|{xyz[2]:+06.2f}", xyz


def _bbox_id(ref: list) -> str:
    """An id for a ``coordinateReceptacleObjectId`` ([type, [x,x,z,z,y,y] in quarter metres])."""
    b = [float(v) / 4 for v in ref[1]]
    return f"{ref[0]}|{b[0]:+06.2f}|{b[4]:+06.2f}|{b[2]:+06.2f}"


def _camel(name: str) -> str:
    """ALFRED CamelCase for a lower-case plan argument (``sinkbasin`` -> ``SinkBasin``)."""
    if not name:
        raise TaskRejected("a plan step or goal names an empty object type")
    resolved = default_catalog().types.resolve(name)
    if resolved is None:
        raise TaskRejected(f"unknown ALFRED type {name!r}")
    return resolved


def map_high_pddl(high_pddl: list[dict], parents: dict[str, str] | None = None) -> tuple[str, ...]:
    """ALFRED's ``plan.high_pddl`` in the Table A.6 grammar (type-level arguments, ``NoOp`` -> ``End``).

    ``GotoLocation`` to a non-receptacle (``desklamp``, ``basketball``) becomes a goto to the receptacle
    the next action's object sits in; ``parents`` maps ALFRED object ids to that receptacle type.
    """
    parents = parents or {}
    plan: list[str] = []
    for i, step in enumerate(high_pddl):
        action = step["discrete_action"]["action"]
        # A slice keeps its object's type here (the simulator marks the instance sliced).
        args = [_camel(a).removesuffix("Sliced") for a in step["discrete_action"].get("args", [])]
        planner = step.get("planner_action", {})
        recep = planner.get("coordinateReceptacleObjectId") or [""]
        recep_type = _camel(recep[0]) if recep[0] else ""
        if action == "GotoLocation":
            target = args[0]
            if not _static(target):
                nxt = high_pddl[i + 1]["planner_action"] if i + 1 < len(high_pddl) else {}
                nxt_recep = (nxt.get("coordinateReceptacleObjectId") or [""])[0]
                by_type = sorted(t for oid, t in parents.items() if oid.split("|")[0] == args[0])
                target = (parents.get(nxt.get("objectId", ""), "")
                          or (_camel(nxt_recep) if nxt_recep and _static(_camel(nxt_recep)) else "")
                          or (by_type[0] if by_type else ""))
                if not target:
                    raise TaskRejected(f"GotoLocation {args[0]}: no receptacle known for that object")
            plan.append(f"GotoLocation {target}")
        elif action == "PickupObject":
            source = recep_type if _static(recep_type) else parents.get(planner.get("objectId", ""), "")
            if not source:
                raise TaskRejected(f"PickupObject {args[0]}: the plan names no receptacle for it")
            plan.append(f"PickupObject {args[0]} {source}")
        elif action == "PutObject":
            plan.append(f"PutObject {args[0]} {args[1]}")
        elif action in _STATE_RECEPTACLE:
            where = _STATE_RECEPTACLE[action]
            if action == "CleanObject" and "Bathtub" in planner.get("objectId", ""):
                where = "BathtubBasin"
            plan.append(f"{action} {args[0]} {where}")
        elif action in ("ToggleObject", "SliceObject"):
            plan.append(f"{action} {args[0]}")
        elif action == "NoOp":
            plan.append("End")
        else:
            raise TaskRejected(f"unknown high-level action {action!r} at step {i}")
    if not plan or plan[-1] != "End":
        plan.append("End")
    return tuple(plan)


def _static(rtype: str) -> bool:
    """Whether ``rtype`` is a static receptacle type (not a movable Bowl/Plate/...)."""
    cat = default_catalog()
    return rtype in cat.receptacle_types and rtype not in cat.movable_receptacles


def _plan_refs(high_pddl: list[dict]) -> list[tuple[str, str]]:
    """(ALFRED id, type) of every static receptacle the plan's planner actions name."""
    refs = []
    for step in high_pddl:
        pa = step.get("planner_action", {})
        if pa.get("receptacleObjectId"):
            rid = pa["receptacleObjectId"]
            refs.append((rid, _camel(rid.split("|")[-1] if rid.count("|") == 4 else rid.split("|")[0])))
        ref = pa.get("coordinateReceptacleObjectId")
        if ref and len(ref) == 2 and len(ref[1]) == 6:
            refs.append((_bbox_id(ref), _camel(ref[0])))
    return [(rid, t) for rid, t in refs if _static(t)]


def _match_plan_id(alfred_id: str, plan_ids: list[str]) -> str:
    """The plan object id naming the same object as a pose id (same type, within 2 cm), else ''."""
    pos = _position(alfred_id)
    for pid in plan_ids:
        ppos = _position(pid)
        if pid.split("|")[0] == alfred_id.split("|")[0] and pos and ppos and math.dist(pos, ppos) < 0.021:
            return pid
    return ""


def _place_objects(data: dict, scene: str) -> tuple[list[ObjectSpec], dict[str, str], int]:
    """Receptacles of the scene plus every pose assigned to a parent; returns (specs, parents, dropped)."""
    cat = default_catalog()
    high = data["plan"].get("high_pddl", [])
    receptacles = {r.object_id: r for r in scene_receptacles(cat, scene)}
    located = {rid: (r.object_type, _position(demangle_pddl_id(rid))) for rid, r in receptacles.items()}
    # A type the layout lacks or has only a generated (position-less) instance of takes the plan's ids.
    for rid, rtype in _plan_refs(high):
        if not any(t == rtype and pos for t, pos in located.values()):
            for gen in [k for k, (t, pos) in located.items() if t == rtype and pos is None]:
                del receptacles[gen], located[gen]
            pid = mangle_alfred_id(rid)
            receptacles[pid] = ObjectSpec(object_id=pid, object_type=rtype, is_receptacle=True)
            located[pid] = (rtype, _position(rid))
    # Where the plan picks each object up: the static receptacle type it names.
    pickup_recep: dict[str, str] = {}
    plan_objects: list[str] = []
    for step in high:
        pa = step.get("planner_action", {})
        if pa.get("objectId") and _position(pa["objectId"]):
            plan_objects.append(pa["objectId"])
        ref = pa.get("coordinateReceptacleObjectId")
        if pa.get("action") == "PickupObject" and ref and _static(_camel(ref[0])):
            pickup_recep.setdefault(pa["objectId"], _camel(ref[0]))
    poses = [_pose_id(p) for p in data["scene"].get("object_poses", [])]
    # Plan objects without a pose (a DeskLamp is not pickupable) carry their position in their id.
    for oid in plan_objects:
        if oid.split("|")[0] in ("DeskLamp", "FloorLamp") and not _match_plan_id(oid, [p for p, _ in poses]):
            poses.append((oid, _position(oid)))
    objects: list[ObjectSpec] = []
    parents: dict[str, str] = {}
    used: set[str] = set()
    dropped = 0
    for alfred_id, xyz in poses:
        try:
            obj_type = _camel(alfred_id.split("|")[0])
        except TaskRejected:
            dropped += 1
            continue
        if alfred_id in used or obj_type in cat.receptacle_types and _static(obj_type):
            continue
        used.add(alfred_id)
        plan_id = _match_plan_id(alfred_id, plan_objects)
        wanted = pickup_recep.get(plan_id, "")
        if obj_type in ("DeskLamp", "FloorLamp"):
            allowed = {"Desk", "SideTable", "Dresser", "CoffeeTable", "DiningTable", "TVStand", "Shelf", "CounterTop"}
        else:
            allowed = cat.compatible_receptacles(obj_type)
        cands = [(rid, pos) for rid, (t, pos) in located.items() if t == wanted] if wanted else []
        cands = cands or [(rid, pos) for rid, (t, pos) in located.items() if t in allowed]
        if not cands:
            dropped += 1  # no compatible receptacle in this scene: the object is left out, counted
            continue
        with_pos = [(rid, pos) for rid, pos in cands if pos is not None]
        parent = min(with_pos, key=lambda c: (math.dist(xyz, c[1]), c[0]))[0] if with_pos else min(cands)[0]
        objects.append(ObjectSpec(object_id=mangle_alfred_id(alfred_id), object_type=obj_type, parent=parent))
        for key in (alfred_id, plan_id):
            if key:
                parents[key] = receptacles[parent].object_type
    return list(receptacles.values()) + objects, parents, dropped


def load_trajectory(path: str | Path) -> Task:
    """Load one ALFRED ``traj_data.json`` as a ``Task``.

    Raises:
        TaskRejected: unreadable file, unknown task type, missing keys, or a plan the grammar cannot express.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise TaskRejected(f"{path}: cannot read JSON ({exc})") from exc
    for key in ("task_type", "pddl_params", "scene", "plan"):
        if key not in data:
            raise TaskRejected(f"{path}: missing key {key!r}")
    if data["task_type"] not in TASK_TYPES:
        raise TaskRejected(f"{path}: task type {data['task_type']!r} is not one of the 7 ALFRED types")
    pp = data["pddl_params"]
    goal = Goal(
        task_type=data["task_type"],
        object_target=_camel(pp.get("object_target", "")) if pp.get("object_target") else "",
        parent_target=_camel(pp["parent_target"]) if pp.get("parent_target") else "",
        mrecep_target=_camel(pp["mrecep_target"]) if pp.get("mrecep_target") else "",
        toggle_target=_camel(pp["toggle_target"]) if pp.get("toggle_target") else "",
        object_sliced=bool(pp.get("object_sliced", False)),
    ) if pp.get("object_target") else None
    if goal is None:
        raise TaskRejected(f"{path}: pddl_params has no object_target")
    scene = f"FloorPlan{data['scene'].get('scene_num', '')}"
    if scene not in default_catalog().scenes:
        raise TaskRejected(f"{path}: scene {scene!r} is not among the 120 ALFRED layouts")
    objects, parents, dropped = _place_objects(data, scene)
    plan = map_high_pddl(data["plan"].get("high_pddl", []), parents)
    anns = tuple(a["task_desc"].strip() for a in data.get("turk_annotations", {}).get("anns", []) if a.get("task_desc"))
    task_id = data.get("task_id") or path.parent.name
    return Task(
        task_id=f"alfred/{path.parent.parent.name}/{path.parent.name}",
        source="alfred",
        scene=scene,
        goal=goal,
        description=describe_goal(goal, variant=0),
        objects=tuple(objects),
        annotations=anns,
        expert_plan=plan,
        extra={"alfred_task_id": task_id, "dropped_objects": dropped, "path": str(path)},
    )


def replay_plan(env, plan: tuple[str, ...]) -> tuple[bool, int]:
    """Replay an ALFRED expert plan in ``env`` (an ``AlfredEnv``); returns (won, plans sent).

    ALFRED's high-level plans leave opening to the low-level controller, so a plan rejected because its
    receptacle is closed is preceded by ``OpenObject R`` (counted) and retried once.
    """
    env.reset()
    sent = 0
    for step in plan:
        if step == "End":
            break
        result = env.step(step)
        sent += 1
        if not result.accepted and "closed" in result.reason and len(step.split()) >= 2:
            env.step(f"OpenObject {step.split()[-1]}")
            result = env.step(step)
            sent += 2
        if result.won:
            return True, sent
        if result.done:
            break
    return env.won, sent
