"""The KG's affordance of a plan: whether the embodied KG says a plan can succeed now (what is where, where
the agent is, what it holds, what is open). Constrained decoding lets Φ_P write only such plans, and
SayCan's affordance term is the same test (its row of ``deder compare``). Plain logic on triples.

Every plan the expert issued in D_exp passes it (procedural and ALFRED-derived episodes, docs/RESULTS.md
session 15): a plan it rules out would have failed in the simulator.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from deder_msgs_py.plans import PLAN_GRAMMAR, SLICERS, plan_names

from deder_kg_node.names import type_of


class _Facts:
    """What the affordance test reads from the KG, computed once per call (type-level names)."""

    def __init__(self, triples: Sequence[tuple[str, str, str]]) -> None:
        facts = [(type_of(s), r, type_of(o)) for s, r, o in triples]
        self.at = {o for s, r, o in facts if s == "Agent" and r == "At"}
        at_instance = {o for s, r, o in triples if s == "Agent" and r == "At"}
        places = {o for s, r, o in triples if (s == "Room" and r == "Has") or r in ("On", "In")}
        self.elsewhere = {type_of(p) for p in places - at_instance}  # a receptacle type with an instance not here
        self.held = {o for s, r, o in facts if s == "Agent" and r == "Holding"}
        # what lies in or on the very receptacle the agent stands at (another countertop's knife is not here)
        self.placed = {(type_of(s), type_of(o)) for s, r, o in triples if r in ("On", "In") and o in at_instance}
        self.closed = {s for s, r, o in facts if r == "Is" and o == "Closed"}
        self.opened = {s for s, r, o in facts if r == "Is" and o == "Open"}
        # the receptacle here is closed: nothing goes into it before it is opened (the simulator refuses it)
        self.shut_here = {type_of(s) for s, r, o in triples if r == "Is" and o == "Closed" and s in at_instance}
        self.here = {s for s, _ in self.placed}  # objects at the agent's location
        # once the KG shows an X sliced, a whole X is not what any goal wants: X is taken up only where a
        # sliced one lies (the plan names the type, and the whole potato on the table looked the same)
        cut = {s for s, r, o in triples if r == "Is" and o == "Sliced"}
        self.cut_types = {type_of(s) for s in cut}
        self.cut_here = {(type_of(s), type_of(o)) for s, r, o in triples
                         if r in ("On", "In") and o in at_instance and s in cut}
        self.slicer_held = bool(self.held & set(SLICERS))

    def puts_into(self, receptacle: str) -> bool:
        """Whether a held object can be put into ``receptacle``: the one here (unless the KG shows it
        closed), or a movable one standing here (a box)."""
        return (receptacle in self.at and receptacle not in self.shut_here) or receptacle in self.here

    def ok(self, plan: str) -> bool:
        """Whether the KG says ``plan`` can succeed now."""
        verb, *args = plan.split()
        if verb == "End":
            return True
        if verb == "GotoLocation":
            return args[0] in self.elsewhere
        if verb == "OpenObject":
            return args[0] in self.at and args[0] in self.closed
        if verb == "CloseObject":
            return args[0] in self.at and args[0] in self.opened
        if verb == "PickupObject":
            return not self.held and (args[0], args[1]) in (self.cut_here if args[0] in self.cut_types else self.placed)
        if verb == "PutObject":
            return args[0] in self.held and self.puts_into(args[1])
        if verb in ("HeatObject", "CoolObject", "CleanObject"):
            return args[0] in self.held and args[1] in self.at
        if verb == "ToggleObject":
            return args[0] in self.here
        if verb == "SliceObject":
            return args[0] in self.here and self.slicer_held
        return False


def affordable(plans: Sequence[str], triples: Sequence[tuple[str, str, str]]) -> list[str]:
    """The plans the KG says can succeed now (type-level names, as plans use them). What the agent can
    pick up, switch on or slice is what lies at the receptacle instance it stands at (since session 19:
    before, any receptacle of the same type, so a second countertop's butter knife made ``PickupObject
    ButterKnife CounterTop`` look possible at the first, where it fails). Nothing is put into the
    receptacle the agent stands at while the KG shows that one closed. Once the KG shows an object of a
    type sliced, that type is picked up only where a sliced one lies. This is the test's definition;
    :func:`affordable_plans` builds the same plans from the facts without trying every one."""
    facts = _Facts(triples)
    return [p for p in plans if facts.ok(p)]


def affordable_plans(entities: Iterable[str], triples: Sequence[tuple[str, str, str]]) -> list[str]:
    """Every grammatical plan over ``entities`` (``admissible_plans``) that the KG ``triples`` afford, in
    ``admissible_plans``' order: ``affordable(admissible_plans(entities), triples)``, built from the
    facts (a KG of 40 names has about 1,000 two-argument plans, of which a handful are afforded;
    ``tests`` check the two agree)."""
    names = plan_names(entities)
    known = set(names)
    f = _Facts(triples)
    pickable = sorted((o, r) for o, r in f.placed | f.cut_here
                      if o != r and o in known and r in known and ((o, r) in f.cut_here) == (o in f.cut_types))
    plans: list[str] = []
    for verb, pattern in PLAN_GRAMMAR.items():
        if not pattern:
            plans.append(verb)
        elif verb == "PickupObject":
            plans.extend(f"{verb} {o} {r}" for o, r in pickable if not f.held)
        elif verb == "PutObject":
            plans.extend(f"{verb} {o} {r}" for o in names if o in f.held for r in names if r != o and f.puts_into(r))
        elif len(pattern) == 2:  # heat, cool, clean: the appliance is the plan's own word
            plans.extend(f"{verb} {o} {pattern[1]}" for o in names if o != pattern[1] and o in f.held
                         and pattern[1] in f.at)
        else:
            plans.extend(f"{verb} {x}" for x in names if f.ok(f"{verb} {x}"))
    return plans
