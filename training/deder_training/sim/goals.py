"""Goal and sub-goal checks per ALFRED task type: SR = every goal condition met, GC = the fraction met.

The conditions and their counts follow ALFRED's ``env/tasks.py`` (``goal_conditions_met`` of each task
class; askforalfred/alfred @0736779): heat/cool/clean count (object placed, object changed, the same
object both), pick_two counts up to two instances in one receptacle, look_at counts (lamp on where the
agent is, object held), movable_recep counts (object in the movable, movable in the parent, both); a
sliced goal adds one condition (some target instance sliced), two for pick_two, and the other conditions
then count sliced instances only (ALFRED checks ``AppleSliced`` objects). Success is every condition
met, which is also the PDDL goal of ``alfworld/gen/goal_library.py``.
"""

from __future__ import annotations

from deder_training.sim.task import Goal
from deder_training.sim.world import World


def _of_type(world: World, object_type: str) -> list[str]:
    return [e for e in world.by_type.get(object_type, ()) if not world.entities[e].is_receptacle]


def _in_type(world: World, obj_id: str, receptacle_type: str) -> bool:
    ents = world.entities
    return any(ents[p].type == receptacle_type for p in ents[obj_id].parents)


def goal_conditions(world: World, goal: Goal) -> tuple[int, int]:
    """(conditions met, total conditions) of ``goal`` in the current ``world``."""
    ents = world.entities
    targets = _of_type(world, goal.object_target)
    if goal.object_sliced:
        targets = [t for t in targets if ents[t].sliceable]
    met, total = 0, 0
    if goal.object_sliced:
        # pick_two counts up to two sliced instances (ALFRED's PickTwoObjAndPlaceTask, and ALFWorld's
        # pick_two_obj_and_place_slice goal wants both sliced); every other type counts one.
        need = 2 if goal.task_type == "pick_two_obj_and_place" else 1
        total += need
        met += min(sum(ents[t].sliced for t in targets), need)
        # Later conditions are about the sliced instance, as ALFRED checks the "<Type>Sliced" objects.
        targets = [t for t in targets if ents[t].sliced]
    task = goal.task_type
    if task == "pick_and_place_simple":
        total += 1
        met += any(_in_type(world, t, goal.parent_target) for t in targets)
    elif task == "pick_two_obj_and_place":
        total += 2
        per_receptacle: dict[str, int] = {}
        for t in targets:
            for p in ents[t].parents:
                if ents[p].type == goal.parent_target:
                    per_receptacle[p] = per_receptacle.get(p, 0) + 1
        met += min(max(per_receptacle.values(), default=0), 2)
    elif task == "look_at_obj_in_light":
        total += 2
        lamps = _of_type(world, goal.toggle_target)
        here = world.agent_location
        met += any(
            ents[lamp].toggled and any(ents[p].location == here for p in ents[lamp].parents)
            for lamp in lamps
        )
        met += world.holding is not None and world.holding in targets
    elif task in ("pick_clean_then_place_in_recep", "pick_heat_then_place_in_recep", "pick_cool_then_place_in_recep"):
        total += 3
        flag = {"pick_clean_then_place_in_recep": "clean", "pick_heat_then_place_in_recep": "hot",
                "pick_cool_then_place_in_recep": "cool"}[task]
        placed = {t for t in targets if _in_type(world, t, goal.parent_target)}
        changed = {t for t in targets if getattr(ents[t], flag)}
        met += bool(placed) + bool(changed) + bool(placed & changed)
    elif task == "pick_and_place_with_movable_recep":
        total += 3
        movables = _of_type(world, goal.mrecep_target)
        filled = {ents[t].container for t in targets if ents[t].container in movables}
        placed = {m for m in movables if _in_type(world, m, goal.parent_target)}
        met += bool(filled) + bool(placed) + bool(filled & placed)
    else:  # Goal.__post_init__ already rejects unknown task types
        raise ValueError(f"unknown task type {task!r}")
    return met, total

