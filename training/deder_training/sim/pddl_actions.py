"""Action semantics on instances, following the preconditions/effects of ALFRED's PDDL domain.

Every function takes entity ids, checks the PDDL precondition, applies the effect and returns an
:class:`Outcome` with the engine's feedback text. A failed precondition changes nothing and returns
``ok=False`` with ``Nothing happens.`` (what the real engine prints) and a reason for logs. Where ALFWorld's
engine text differs from the raw domain, the engine wins: toggling always reports ``You turn on`` because
the grammar keys on ``isToggled``, which no action clears. Extensions beyond ALFWorld (which drops them):
putting an object into a movable receptacle (bowl, plate, pot...) for ``pick_and_place_with_movable_recep``,
and cleaning in a BathtubBasin (ALFRED cleans under either basin's faucet).
"""

from __future__ import annotations

from dataclasses import dataclass

from deder_training.sim import observations as obs
from deder_training.sim.scenes import SceneCatalog
from deder_training.sim.world import World

EXTRA_CLEAN_RECEPTACLES = frozenset({"BathtubBasin"})


@dataclass(frozen=True, slots=True)
class Outcome:
    """The result of one action: success, the feedback text and why it failed (``""`` on success)."""

    ok: bool
    text: str
    reason: str = ""


def fail(reason: str) -> Outcome:
    """A failed precondition: the engine's ``Nothing happens.`` plus a reason."""
    return Outcome(False, obs.NOTHING_HAPPENS, reason)


def _remember(world: World, receptacle_id: str) -> None:
    """The agent looked into a receptacle: remember where each object was seen."""
    world.visited.add(receptacle_id)
    for o in world.contents[receptacle_id]:
        world.last_seen[o] = receptacle_id


def goto(world: World, r_id: str) -> Outcome:
    """GotoLocation: move to the location of receptacle ``r_id`` (always possible)."""
    r = world.get(r_id)
    if not r.is_receptacle:
        return fail(f"{r.name} is not a receptacle one can go to")
    world.agent_location = r.location
    world.at_receptacle = r_id
    if not r.openable or r.opened:
        _remember(world, r_id)
    return Outcome(True, obs.describe_arrival(world, r_id))


def _here(world: World, r_id: str) -> str:
    r = world.get(r_id)
    if not r.is_receptacle:
        return f"{r.name} is not a receptacle"
    if r.location != world.agent_location:
        return f"{r.name} is not at the agent's location"
    return ""


def open_receptacle(world: World, r_id: str) -> Outcome:
    """OpenObject: an openable, closed receptacle at the agent's location."""
    r = world.get(r_id)
    if why := _here(world, r_id):
        return fail(why)
    if not r.openable:
        return fail(f"{r.name} cannot be opened")
    if r.opened:
        return fail(f"{r.name} is already open")
    r.opened = True
    _remember(world, r_id)
    return Outcome(True, f"You open the {r.name}. {obs.describe_receptacle(world, r_id)}")


def close_receptacle(world: World, r_id: str) -> Outcome:
    """CloseObject: an openable, open receptacle at the agent's location."""
    r = world.get(r_id)
    if why := _here(world, r_id):
        return fail(why)
    if not r.openable or not r.opened:
        return fail(f"{r.name} is not open")
    r.opened = False
    return Outcome(True, f"You close the {r.name}.")


def take(world: World, o_id: str, r_id: str) -> Outcome:
    """PickupObject: hand empty, ``o`` pickupable and in ``r``, ``r`` here and open if openable."""
    o, r = world.get(o_id), world.get(r_id)
    if why := _here(world, r_id):
        return fail(why)
    if world.holding is not None:
        return fail(f"hands are full (holding {world.get(world.holding).name})")
    if r_id not in o.parents:
        return fail(f"{o.name} is not in/on {r.name}")
    if r.openable and not r.opened:
        return fail(f"{r.name} is closed")
    if not o.pickupable:
        return fail(f"{o.name} cannot be picked up")
    world.remove_from(o_id, r_id)  # PDDL: only this inReceptacle fact goes; others stay
    world.holding = o_id
    o.object_location = ""
    world.last_seen.pop(o_id, None)
    return Outcome(True, f"You pick up the {o.name} from the {r.name}.")


def put(world: World, o_id: str, target_id: str, catalog: SceneCatalog) -> Outcome:
    """PutObject into a receptacle here (open if openable, type-compatible), or into a movable receptacle."""
    o, t = world.get(o_id), world.get(target_id)
    if world.holding != o_id:
        return fail(f"not holding {o.name}")
    if not t.is_receptacle:
        return _put_inside(world, o_id, target_id, catalog)
    if why := _here(world, target_id):
        return fail(why)
    if t.openable and not t.opened:
        return fail(f"{t.name} is closed")
    if not world.can_contain(t.type, o.type):
        return fail(f"a {o.type} does not fit in/on a {t.type}")
    world.holding = None
    o.object_location = world.agent_location
    world.place(o_id, target_id)
    world.last_seen[o_id] = target_id
    return Outcome(True, f"You put the {o.name} in/on the {t.name}.")


def _put_inside(world: World, o_id: str, m_id: str, catalog: SceneCatalog) -> Outcome:
    o, m = world.get(o_id), world.get(m_id)
    if not m.receptacle_object:
        return fail(f"{m.name} is not a receptacle")
    if not any(world.is_accessible(p) for p in m.parents):
        return fail(f"{m.name} is not visible here")
    if not world.can_contain(m.type, o.type):
        return fail(f"a {o.type} does not fit in a {m.type}")
    world.holding = None
    o.object_location = world.agent_location
    world.place_inside(o_id, m_id)
    world.last_seen[o_id] = m.parents[0]
    return Outcome(True, f"You put the {o.name} in/on the {m.name}.")


def toggle(world: World, o_id: str) -> Outcome:
    """ToggleObject: a toggleable object in/on a receptacle at the agent's location."""
    o = world.get(o_id)
    if not o.toggleable:
        return fail(f"{o.name} has no switch")
    if not any(world.get(p).location == world.agent_location for p in o.parents):
        return fail(f"{o.name} is not at the agent's location")
    o.is_on = not o.is_on
    o.toggled = True
    return Outcome(True, f"You turn on the {o.name}.")


def slice_object(world: World, o_id: str, knife_id: str, catalog: SceneCatalog) -> Outcome:
    """SliceObject: a knife (or butter knife) in hand, a sliceable object visible here."""
    o, k = world.get(o_id), world.get(knife_id)
    if world.holding != knife_id or k.type not in catalog.domain_rules["SliceObject"]:
        return fail(f"not holding a knife (need {sorted(catalog.domain_rules['SliceObject'])})")
    if not o.sliceable:
        return fail(f"{o.name} cannot be sliced")
    if not any(world.is_accessible(p) for p in o.parents):
        return fail(f"{o.name} is not visible here")
    o.sliced = True
    return Outcome(True, f"You sliced the {o.name} with the {k.name}.")


def _state_change(world: World, o_id: str, r_id: str, action: str, catalog: SceneCatalog) -> str:
    o, r = world.get(o_id), world.get(r_id)
    if world.holding != o_id:
        return f"not holding {o.name}"
    if why := _here(world, r_id):
        return why
    allowed = catalog.domain_rules[action] | (EXTRA_CLEAN_RECEPTACLES if action == "CleanObject" else frozenset())
    if r.type not in allowed:
        return f"{action} needs one of {sorted(allowed)}, not {r.name}"
    flag = {"HeatObject": o.heatable, "CoolObject": o.coolable, "CleanObject": o.cleanable}[action]
    return "" if flag else f"{o.name} cannot be changed by {action}"


def heat(world: World, o_id: str, r_id: str, catalog: SceneCatalog) -> Outcome:
    """HeatObject: holding a heatable object at a microwave; it becomes hot (and no longer cool)."""
    if why := _state_change(world, o_id, r_id, "HeatObject", catalog):
        return fail(why)
    o = world.get(o_id)
    o.hot, o.cool = True, False
    return Outcome(True, f"You heat the {o.name} using the {world.get(r_id).name}.")


def cool(world: World, o_id: str, r_id: str, catalog: SceneCatalog) -> Outcome:
    """CoolObject: holding a coolable object at a fridge; it becomes cool (and no longer hot)."""
    if why := _state_change(world, o_id, r_id, "CoolObject", catalog):
        return fail(why)
    o = world.get(o_id)
    o.cool, o.hot = True, False
    return Outcome(True, f"You cool the {o.name} using the {world.get(r_id).name}.")


def clean(world: World, o_id: str, r_id: str, catalog: SceneCatalog) -> Outcome:
    """CleanObject: holding a cleanable object at a sink basin; it becomes clean."""
    if why := _state_change(world, o_id, r_id, "CleanObject", catalog):
        return fail(why)
    o = world.get(o_id)
    o.clean = True
    return Outcome(True, f"You clean the {o.name} using the {world.get(r_id).name}.")


def examine(world: World, e_id: str) -> Outcome:
    """examineReceptacle (one here) or examineObject (held, or in an accessible receptacle here)."""
    e = world.get(e_id)
    if e.is_receptacle:
        if why := _here(world, e_id):
            return fail(why)
        if not e.openable or e.opened:
            _remember(world, e_id)
        return Outcome(True, obs.describe_receptacle(world, e_id))
    if world.holding != e_id and not any(world.is_accessible(p) for p in e.parents):
        return fail(f"{e.name} is not visible here")
    return Outcome(True, obs.describe_object(world, e_id))
