"""ALFWorld's observation text, following the grammar every ALFWorld ``game.tw-pddl`` ships.

The forms (``You arrive at loc 14. On the desk 1, you see ...``, ``The fridge 1 is closed.``, list
punctuation ``a x, and a y``, ``nothing`` for an empty list, the article always ``a``) come from that
grammar and were checked against the real engine transcripts in ``data/alfworld/transcripts``.
"""

from __future__ import annotations

from deder_training.sim.world import World

NOTHING_HAPPENS = "Nothing happens."


def list_things(names: list[str]) -> str:
    """ALFWorld's list: ``a x``, ``a x, and a y``, ``a x, a y, and a z``; ``nothing`` when empty."""
    if not names:
        return "nothing"
    items = [f"a {n}" for n in names]
    if len(items) == 1:
        return items[0]
    return ", ".join(items[:-1]) + ", and " + items[-1]


def contents_names(world: World, receptacle_id: str) -> list[str]:
    """Display names of what is in/on a receptacle, in the engine's order (sorted ids)."""
    ents = world.entities
    return [ents[o].name for o in world.contents[receptacle_id]]


def describe_receptacle(world: World, receptacle_id: str) -> str:
    """``examineReceptacle.feedback``: open/closed state for openables, else what is on it."""
    r = world.entities[receptacle_id]
    if r.openable and r.opened:
        return f"The {r.name} is open. In it, you see {list_things(contents_names(world, receptacle_id))}."
    if r.openable:
        return f"The {r.name} is closed."
    return f"On the {r.name}, you see {list_things(contents_names(world, receptacle_id))}."


def describe_room(world: World) -> str:
    """``look`` in the middle of the room: every receptacle in the scene."""
    names = [world.entities[r].name for r in world.receptacles]
    return f"You are in the middle of a room. Looking quickly around you, you see {list_things(names)}."


def describe_look(world: World) -> str:
    """``look``: the receptacles the agent faces and loose objects next to them, or the room."""
    here = world.visible_receptacles()
    if not here:
        return describe_room(world)
    ents = world.entities
    names = [ents[r].name for r in here]
    facing = names[0] if len(names) == 1 else ", ".join(names[:-1]) + ", and " + names[-1]
    # The grammar's list_objects_on_the_floor: objects at this location not in/on a receptacle here.
    # (No transcript contains a `look` at a receptacle, so this form is unchecked against the engine.)
    loose = sorted((e for e in ents.values() if e.object_location == world.agent_location and not e.is_receptacle
                    and any(r not in e.parents for r in here)), key=lambda e: e.key)
    return f"You are facing the {facing}. Next to it, you see {list_things([e.name for e in loose])}."


def describe_arrival(world: World, receptacle_id: str) -> str:
    """``GotoLocation.feedback``."""
    loc = world.location_names[world.entities[receptacle_id].location]
    return f"You arrive at {loc}. {describe_receptacle(world, receptacle_id)}"


def describe_object(world: World, obj_id: str) -> str:
    """``examineObject.feedback``, the first matching rule of the game grammar."""
    o = world.entities[obj_id]
    if o.receptacle_object:
        inside = [world.entities[i].name for i in world.inner.get(obj_id, [])]
        return f"This is a normal {o.name}. In it, you see {list_things(inside)}."
    if o.sliced:
        adjectives = " and ".join(a for a, on in (("hot", o.hot), ("cool", o.cool), ("clean", o.clean)) if on)
        if o.clean and (o.hot or o.cool):
            return f"This is a {'hot' if o.hot else 'cool'} and clean sliced {o.name}."
        if adjectives:
            return f"This is a {adjectives} sliced {o.name}."
    if o.clean and o.hot:
        return f"This is a hot and clean {o.name}."
    if o.clean and o.cool:
        return f"This is a cool and clean {o.name}."
    if o.hot:
        return f"This is a hot {o.name}."
    if o.clean:
        return f"This is a clean {o.name}."
    if o.cool:
        return f"This is a cold {o.name}."
    if o.toggleable:
        return f"This {o.name} is {'on' if o.toggled else 'off'}."
    if o.sliced:
        return f"This is a sliced {o.name}."
    return f"There's nothing special about {o.name}."


def describe_inventory(world: World) -> str:
    """``inventory.feedback``."""
    if world.holding is None:
        return "You are not carrying anything."
    return f"You are carrying: a {world.entities[world.holding].name}."
