"""The hand rules' goal reading, as a baseline for the learned reader (``deder goals eval --goal-reader rules``).

On the robot the rules correct Φ_R's goal rationale (``goal_grounding.instruction_goal``: ``ground_goal``
over the instruction's words). Without Φ_R, this baseline gives ``instruction_goal`` a seed goal built from
the words alone, and ``ground_goal`` does the rest (the lamp, the state, the count, the slice, the target,
the bare knife, the movable receptacle kept only when named):

* object: the first carriable type the words name (``grounding.named_objects``); none: no reading;
* receptacle: the first candidate of the words' target (``instruction.said_target``), else ``countertop``
  (ALFRED train's most frequent receptacle);
* the seed is ``put <o> in a <m> and then put them in <r>`` when a later carriable type named is a movable
  receptacle (``grounding.MOVABLE_RECEPTACLES``) other than the target, else ``put a <o> in <r>``.

A task that is itself a goal template (``instruction_goal`` gives None for it) reads as its own template.
The reading's slots are the template's, the names mapped back to ALFRED's CamelCase; it has no probabilities.
"""

from __future__ import annotations

import functools

from deder_kg_node.goal_reader import KINDS, SLOTS
from deder_task.goal_grounding import instruction_goal, seen_lamp_goal, seen_target_goal
from deder_task.goal_templates import GOAL, STATES, goal_match, normal_text, render_goal
from deder_task.grounding import LAMPS, MOVABLE_RECEPTACLES, alfred_types, named_objects
from deder_task.instruction import said_state, said_target, says_slice

_TYPES = {"simple": "pick_and_place_simple", "two": "pick_two_obj_and_place", "look": "look_at_obj_in_light",
          "movable": "pick_and_place_with_movable_recep"}
_STATE_TYPES = {state: kind for kind, (_, state) in KINDS.items() if state}


@functools.cache
def _camel() -> dict[str, str]:
    return {t.lower(): t for t in (*alfred_types(), *LAMPS, *MOVABLE_RECEPTACLES)}


def seed_goal(task: str) -> str | None:
    """The seed goal template built from ``task``'s words (the module's docstring), or None."""
    objects = named_objects(task)
    if not objects:
        return None
    movable = [t for t in objects if t in MOVABLE_RECEPTACLES]
    carried = [t for t in objects if t not in MOVABLE_RECEPTACLES]
    o = (carried or objects)[0]
    target = said_target(task, said_state(task), o)
    r = target[0].lower() if target else "countertop"
    g = {"o": o.lower(), "r": r, "sl": "sliced " if says_slice(task) else None}
    if movable and carried and movable[0].lower() != r:
        return render_goal("movable", {**g, "m": movable[0].lower()})
    return render_goal("simple", g)


def rules_goal(task: str) -> str | None:
    """The goal template the hand rules read ``task`` as, or None."""
    seed = seed_goal(task)
    goal = instruction_goal(task, [""] * GOAL + [seed]) if seed else None
    if goal is None and goal_match(task) is not None and instruction_goal(task, [""] * GOAL + [task]) is None:
        return normal_text(task)  # a goal template itself: instruction_goal reads none from it
    return goal


def template_slots(goal: str | None) -> dict | None:
    """The slots (``SLOTS``, CamelCase types) of a goal-template text, or None for none."""
    matched = goal_match(goal) if goal else None
    if matched is None:
        return None
    kind, g = matched
    camel = _camel()
    name = lambda key: camel.get(g.get(key) or "", g.get(key) or "")  # noqa: E731
    task_type = _STATE_TYPES[STATES[g["s"]]] if kind == "state" else _TYPES[kind]
    out = {"kind": task_type, "object": name("o"), "receptacle": name("r"), "mrecep": name("m"),
           "lamp": name("l"), "sliced": bool(g.get("sl"))}
    return {s: out[s] for s in SLOTS}


def rules_slots(task: str, room=None) -> dict | None:
    """The hand rules' slots for ``task`` (``rules_goal``), or None when they read no goal. With ``room``
    (the room's CamelCase types), the rules kg_node applies as the room is seen settle the lamp and an
    ambiguous receptacle on it (``goal_grounding.seen_lamp_goal``, ``seen_target_goal``)."""
    goal = rules_goal(task)
    if goal is not None and room:
        for seen_goal in (seen_lamp_goal, seen_target_goal):
            goal = seen_goal(goal, task, room) or goal
    return template_slots(goal)
