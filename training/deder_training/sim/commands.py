"""ALFWorld instance commands (``go to desk 1``, ``take apple 1 from countertop 1``): parse and run.

The verbs and their argument shapes are the templates of ALFWorld's ``game.tw-pddl`` grammar
(``take {o} from {r}``, ``put {o} in/on {r}``, ``heat {o} with {r}``, ``use {o}``, ...); ``put`` also
accepts ``in``, ``on`` and ``into``.
"""

from __future__ import annotations

import re

from deder_training.sim import observations as obs
from deder_training.sim import pddl_actions
from deder_training.sim.pddl_actions import Outcome
from deder_training.sim.scenes import SceneCatalog
from deder_training.sim.world import World

_NAME = r"([a-z]+(?: \d+)?)"
_PATTERNS: tuple[tuple[str, re.Pattern[str]], ...] = tuple(
    (verb, re.compile(pattern))
    for verb, pattern in (
        ("goto", rf"go to {_NAME}"),
        ("take", rf"take {_NAME} from {_NAME}"),
        ("put", rf"put {_NAME} (?:in/on|in|on|into) {_NAME}"),
        ("open", rf"open {_NAME}"),
        ("close", rf"close {_NAME}"),
        ("use", rf"use {_NAME}"),
        ("heat", rf"heat {_NAME} with {_NAME}"),
        ("cool", rf"cool {_NAME} with {_NAME}"),
        ("clean", rf"clean {_NAME} with {_NAME}"),
        ("slice", rf"slice {_NAME} with {_NAME}"),
        ("examine", rf"examine {_NAME}"),
        ("inventory", r"inventory"),
        ("look", r"look"),
    )
)


def parse_command(command: str) -> tuple[str, tuple[str, ...]] | None:
    """``"take apple 1 from desk 1"`` -> ``("take", ("apple 1", "desk 1"))``; None if no template fits."""
    text = " ".join(command.strip().lower().split())
    for verb, pattern in _PATTERNS:
        match = pattern.fullmatch(text)
        if match:
            return verb, match.groups()
    return None


def run_command(world: World, command: str, catalog: SceneCatalog) -> Outcome:
    """Execute one instance command on ``world``; unknown verbs or names fail with a reason."""
    parsed = parse_command(command)
    if parsed is None:
        return pddl_actions.fail(f"not a Table A.6 plan or an ALFWorld command: {command!r}")
    verb, names = parsed
    ids = []
    for name in names:
        entity_id = world.by_name.get(name)
        if entity_id is None:
            return pddl_actions.fail(f"no {name!r} in this room")
        ids.append(entity_id)
    if verb == "goto":
        return pddl_actions.goto(world, ids[0])
    if verb == "take":
        return pddl_actions.take(world, ids[0], ids[1])
    if verb == "put":
        return pddl_actions.put(world, ids[0], ids[1], catalog)
    if verb == "open":
        return pddl_actions.open_receptacle(world, ids[0])
    if verb == "close":
        return pddl_actions.close_receptacle(world, ids[0])
    if verb == "use":
        return pddl_actions.toggle(world, ids[0])
    if verb == "heat":
        return pddl_actions.heat(world, ids[0], ids[1], catalog)
    if verb == "cool":
        return pddl_actions.cool(world, ids[0], ids[1], catalog)
    if verb == "clean":
        return pddl_actions.clean(world, ids[0], ids[1], catalog)
    if verb == "slice":
        return pddl_actions.slice_object(world, ids[0], ids[1], catalog)
    if verb == "examine":
        return pddl_actions.examine(world, ids[0])
    if verb == "inventory":
        return Outcome(True, obs.describe_inventory(world))
    return Outcome(True, obs.describe_look(world))


def admissible_commands(world: World, catalog: SceneCatalog) -> list[str]:
    """Every instance command whose precondition holds now, sorted like ALFWorld's list."""
    ents = world.entities
    cmds = {"inventory", "look"} | {f"go to {ents[r].name}" for r in world.receptacles}
    held = ents[world.holding] if world.holding is not None else None
    rules = catalog.domain_rules
    for r_id in world.visible_receptacles():
        r = ents[r_id]
        cmds.add(f"examine {r.name}")
        if r.openable:
            cmds.add(f"{'close' if r.opened else 'open'} {r.name}")
        open_ok = not r.openable or r.opened
        for o_id in world.contents[r_id]:
            o = ents[o_id]
            if o.toggleable:
                cmds.add(f"use {o.name}")
            if not open_ok:
                continue
            cmds.add(f"examine {o.name}")
            if held is None and o.pickupable:
                cmds.add(f"take {o.name} from {r.name}")
            if held is not None and held.type in rules["SliceObject"] and o.sliceable:
                cmds.add(f"slice {o.name} with {held.name}")
            if held is not None and o.receptacle_object and world.can_contain(o.type, held.type):
                cmds.add(f"put {held.name} in/on {o.name}")
        if held is None:
            continue
        if open_ok and world.can_contain(r.type, held.type):
            cmds.add(f"put {held.name} in/on {r.name}")
        for verb, action, flag in (("heat", "HeatObject", held.heatable), ("cool", "CoolObject", held.coolable),
                                   ("clean", "CleanObject", held.cleanable)):
            allowed = rules[action] | (pddl_actions.EXTRA_CLEAN_RECEPTACLES if verb == "clean" else frozenset())
            if flag and r.type in allowed:
                cmds.add(f"{verb} {held.name} with {r.name}")
    if held is not None:
        cmds.add(f"examine {held.name}")
    return sorted(cmds)
