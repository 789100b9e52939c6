"""Load an ALFWorld game (``game.tw-pddl`` + sibling ``traj_data.json``) into a :class:`Task`.

``pddl_problem`` holds the full initial state (every instance, ``inReceptacle``, ``receptacleAtLocation``,
``openable``, ``isCool``, the agent's start); the goal comes from the trajectory's ``pddl_params`` and
``task_type``; the goal text is the one the game's grammar shows (``Your task is to: ...``).
"""

from __future__ import annotations

import json
import re
from collections import Counter
from pathlib import Path

from deder_training.sim.task import TASK_TYPES, Goal, ObjectSpec, Task, TaskRejected

_FACT = re.compile(r"\((\w+) ([^\s()]+)(?: ([^\s()]+))?\)")
_DECL = re.compile(r"^\s*(\S+) - (object|receptacle|location)\s*$", re.M)
_TASK_TEXT = re.compile(r'"task": \[\s*\{\s*"rhs": "Your task is to: (.*?)"', re.S)


def _section(problem: str, start: str, end: str | None) -> str:
    i = problem.find(start)
    if i < 0:
        raise TaskRejected(f"pddl_problem has no {start} section")
    j = problem.find(end, i) if end else len(problem)
    return problem[i: j if j >= 0 else len(problem)]


def expert_plan(traj: dict) -> tuple[str, ...]:
    """ALFRED's ``plan.high_pddl`` as Table A.6 strings with CamelCase types (NoOp becomes End)."""
    from deder_training.sim.scenes import default_catalog  # noqa: PLC0415 - keeps the loader import light

    types = default_catalog().types
    plans = []
    for step in traj.get("plan", {}).get("high_pddl", []):
        action = step.get("discrete_action", {}).get("action", "")
        if action == "NoOp":
            plans.append("End")
            continue
        args = [types.resolve(a) or a for a in step["discrete_action"].get("args", []) if a]
        plans.append(" ".join([action, *args]))
    return tuple(plans)


def _unsolvable_detail(goal: Goal, specs: list[ObjectSpec]) -> str:
    """A visible cause for an unsolvable game, where there is one: a goal object in no receptacle."""
    for role, otype in (("toggle target", goal.toggle_target), ("target", goal.object_target)):
        instances = [s for s in specs if s.object_type == otype and not s.is_receptacle]
        if otype and instances and all(s.parent is None for s in instances):
            return f": every {role} {otype} is in no receptacle, so no action can reach it"
    return ""


def load_game(game_path: str | Path, allow_unsolvable: bool = False) -> Task:
    """Parse one ALFWorld game into a Task whose world can be built; raises TaskRejected(reason) for an
    unsupported, unreadable or malformed game (binary bytes, wrong JSON types, null fields) and for one
    whose initial state the simulator cannot build, so every evaluation path rejects the same games."""
    path = Path(game_path)
    try:
        game = json.loads(path.read_text(encoding="utf-8"))
        traj = json.loads((path.parent / "traj_data.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:  # ValueError: bad JSON and undecodable bytes alike
        raise TaskRejected(f"cannot read {path} or its traj_data.json: {err}") from err
    if not isinstance(game, dict) or not isinstance(game.get("pddl_problem"), str):
        raise TaskRejected(f"{path}: not a game.tw-pddl file (no pddl_problem text)")
    if not isinstance(traj, dict):
        raise TaskRejected(f"{path.parent / 'traj_data.json'}: expected a JSON object, got {type(traj).__name__}")
    try:
        task = _parse_game(path, game, traj, allow_unsolvable)
    except (AttributeError, TypeError, KeyError) as err:  # a field of the wrong type, or null
        raise TaskRejected(f"malformed game fields ({type(err).__name__}: {err})") from err
    from deder_training.sim.world import build_world  # noqa: PLC0415 - keeps the loader import light

    try:
        build_world(task)
    except (ValueError, KeyError) as err:
        raise TaskRejected(f"its initial state cannot be built: {err}") from err
    return task


def _parse_game(path: Path, game: dict, traj: dict, allow_unsolvable: bool) -> Task:
    """load_game's parsing of a game and trajectory already read as JSON objects."""
    task_type = traj.get("task_type", "")
    if not isinstance(task_type, str) or task_type not in TASK_TYPES:
        raise TaskRejected(f"task_type {task_type!r} is not one of the 7 ALFRED task types")
    params = traj.get("pddl_params") or {}
    try:
        goal = Goal(task_type=task_type, object_target=params.get("object_target", ""),
                    parent_target=params.get("parent_target", "") or "",
                    mrecep_target=params.get("mrecep_target", "") or "",
                    toggle_target=params.get("toggle_target", "") or "",
                    object_sliced=bool(params.get("object_sliced", False)))
    except ValueError as err:
        raise TaskRejected(f"bad pddl_params: {err}") from err

    problem = game["pddl_problem"]
    decls = _DECL.findall(_section(problem, "(:objects", "(:init"))
    facts: dict[str, list[tuple[str, str | None]]] = {}
    for name, a, b in _FACT.findall(_section(problem, "(:init", "(:goal")):
        facts.setdefault(name, []).append((a, b or None))
    unary = {name: {a for a, _ in facts.get(name, [])} for name in
             ("openable", "opened", "pickupable", "isToggled", "isSliced", "isHot", "isCool", "isClean")}
    types = {a: b[: -len("Type")] for pred in ("objectType", "receptacleType") for a, b in facts.get(pred, [])}
    in_recep: dict[str, list[str]] = {}
    for obj, recep in facts.get("inReceptacle", []):
        in_recep.setdefault(obj, []).append(recep)
    in_object = dict(facts.get("inReceptacleObject", []))
    at_location = dict(facts.get("receptacleAtLocation", []))
    object_at = dict(facts.get("objectAtLocation", []))
    starts = [loc for agent, loc in facts.get("atLocation", []) if agent.startswith("agent")]
    if len(starts) != 1:
        raise TaskRejected(f"expected one agent start location, found {len(starts)}")

    specs, untyped = [], []
    for entity_id, kind in decls:
        if kind == "location" or ("_bar_" not in entity_id):
            continue  # type declarations ("Apple - object") carry no instance
        if entity_id not in types:
            untyped.append(entity_id)  # no type fact: no action can ground it, so it is left out
            continue
        is_recep = kind == "receptacle"
        if is_recep and entity_id not in at_location:
            raise TaskRejected(f"receptacle {entity_id} has no location")
        specs.append(ObjectSpec(
            object_id=entity_id, object_type=types[entity_id], is_receptacle=is_recep,
            parent=(in_recep.get(entity_id) or [None])[0], also_in=tuple(in_recep.get(entity_id, [])[1:]),
            opened=entity_id in unary["opened"],
            toggled=entity_id in unary["isToggled"], sliced=entity_id in unary["isSliced"],
            location=at_location.get(entity_id, "") if is_recep else object_at.get(entity_id, ""), openable=entity_id in unary["openable"],
            pickupable=entity_id in unary["pickupable"], hot=entity_id in unary["isHot"],
            cool=entity_id in unary["isCool"], clean=entity_id in unary["isClean"],
            container=in_object.get(entity_id),
        ))
    present = Counter(s.object_type for s in specs)
    for role, needed in (("object_target", goal.object_target), ("parent_target", goal.parent_target),
                         ("toggle_target", goal.toggle_target), ("mrecep_target", goal.mrecep_target)):
        if needed and not present[needed]:
            raise TaskRejected(f"goal {role} {needed!r} has no instance in the scene")
    if not game.get("solvable", True) and not allow_unsolvable:
        raise TaskRejected("the ALFWorld engine marks this game unsolvable (solvable=false)"
                           + _unsolvable_detail(goal, specs))
    match = _TASK_TEXT.search(game.get("grammar", ""))
    description = match.group(1) if match else f"{task_type} {goal.object_target}"
    scene = traj.get("scene") or {}
    anns = tuple(str(a.get("task_desc") or "") for a in (traj.get("turk_annotations") or {}).get("anns") or [])
    return Task(
        task_id=traj.get("task_id", path.parent.name), source="alfworld",
        scene=f"FloorPlan{scene.get('scene_num', '')}" if scene.get("scene_num") is not None else "",
        goal=goal, description=description, objects=tuple(specs), annotations=anns,
        expert_plan=expert_plan(traj),
        extra={"game_path": str(path), "start_location": starts[0],
               "locations": tuple(e for e, kind in decls if kind == "location"),
               "solvable": bool(game.get("solvable", True)), "untyped": tuple(untyped),
               "can_contain": frozenset((r[: -len("Type")], o[: -len("Type")])
                                        for r, o in facts.get("canContain", []))},
    )


def load_split(root: str | Path, allow_unsolvable: bool = False) -> tuple[list[Task], Counter]:
    """Load every ``*/*/game.tw-pddl`` under ``root``; returns the tasks and a Counter of reject reasons."""
    tasks, rejected = [], Counter()
    for game in sorted(Path(root).glob("*/*/game.tw-pddl")):
        try:
            tasks.append(load_game(game, allow_unsolvable=allow_unsolvable))
        except TaskRejected as err:
            rejected[err.reason] += 1
    return tasks, rejected


__all__ = ["TaskRejected", "load_game", "load_split", "expert_plan"]
