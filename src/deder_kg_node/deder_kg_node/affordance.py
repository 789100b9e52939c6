"""The KG's affordance of a plan: whether the embodied KG says a plan can succeed now (what is where, where
the agent is, what it holds, what is open). Constrained decoding lets Φ_P write only such plans, and
SayCan's affordance term is the same test (its row of ``deder compare``). Plain logic on triples.

Every plan the expert issued in D_exp passes it (procedural and ALFRED-derived episodes, docs/RESULTS.md
session 15): a plan it rules out would have failed in the simulator.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from deder_msgs_py.plans import SLICERS, admissible_plans

from deder_kg_node.names import type_of


def affordable(plans: Sequence[str], triples: Sequence[tuple[str, str, str]]) -> list[str]:
    """The plans the KG says can succeed now (type-level names, as plans use them). What the agent can
    pick up, switch on or slice is what lies at the receptacle instance it stands at (since session 19:
    before, any receptacle of the same type, so a second countertop's butter knife made ``PickupObject
    ButterKnife CounterTop`` look possible at the first, where it fails). Nothing is put into the
    receptacle the agent stands at while the KG shows that one closed. Once the KG shows an object of a
    type sliced, that type is picked up only where a sliced one lies."""
    facts = [(type_of(s), r, type_of(o)) for s, r, o in triples]
    at = {o for s, r, o in facts if s == "Agent" and r == "At"}
    at_instance = {o for s, r, o in triples if s == "Agent" and r == "At"}
    places = {o for s, r, o in triples if (s == "Room" and r == "Has") or r in ("On", "In")}
    elsewhere = {type_of(p) for p in places - at_instance}  # a receptacle type with an instance not here
    held = {o for s, r, o in facts if s == "Agent" and r == "Holding"}
    # what lies in or on the very receptacle the agent stands at (another countertop's knife is not here)
    placed = {(type_of(s), type_of(o)) for s, r, o in triples if r in ("On", "In") and o in at_instance}
    closed = {s for s, r, o in facts if r == "Is" and o == "Closed"}
    opened = {s for s, r, o in facts if r == "Is" and o == "Open"}
    # the receptacle here is closed: nothing goes into it before it is opened (the simulator refuses it)
    shut_here = {type_of(s) for s, r, o in triples if r == "Is" and o == "Closed" and s in at_instance}
    here = {s for s, _ in placed}  # objects at the agent's location
    # once the KG shows an X sliced, a whole X is not what any goal wants: X is taken up only where a
    # sliced one lies (the plan names the type, and the whole potato on the table looked the same)
    cut = {s for s, r, o in triples if r == "Is" and o == "Sliced"}
    cut_types = {type_of(s) for s in cut}
    cut_here = {(type_of(s), type_of(o)) for s, r, o in triples if r in ("On", "In") and o in at_instance and s in cut}

    def ok(plan: str) -> bool:
        verb, *args = plan.split()
        if verb == "End":
            return True
        if verb == "GotoLocation":
            return args[0] in elsewhere
        if verb == "OpenObject":
            return args[0] in at and args[0] in closed
        if verb == "CloseObject":
            return args[0] in at and args[0] in opened
        if verb == "PickupObject":
            return not held and (args[0], args[1]) in (cut_here if args[0] in cut_types else placed)
        if verb == "PutObject":  # into the receptacle here, or into a movable one standing here (a box)
            return args[0] in held and ((args[1] in at and args[1] not in shut_here) or args[1] in here)
        if verb in ("HeatObject", "CoolObject", "CleanObject"):
            return args[0] in held and args[1] in at
        if verb == "ToggleObject":
            return args[0] in here
        if verb == "SliceObject":
            return args[0] in here and bool(held & set(SLICERS))
        return False

    return [p for p in plans if ok(p)]


def affordable_plans(entities: Iterable[str], triples: Sequence[tuple[str, str, str]]) -> list[str]:
    """Every grammatical plan over ``entities`` (``admissible_plans``) that the KG ``triples`` afford."""
    return affordable(admissible_plans(entities), triples)
