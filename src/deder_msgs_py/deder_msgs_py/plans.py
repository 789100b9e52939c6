"""The plan language of ``/deder/plan`` (the paper's Table A.6): each verb's argument pattern, and every
grammatical plan over a set of KG entity names. Shared by the planner's constrained decoding, the KG's
affordance test and the baselines; plain logic.
"""

from __future__ import annotations

from collections.abc import Iterable

# Table A.6: verb -> argument pattern; O = object, R = receptacle, a literal name is a fixed argument.
PLAN_GRAMMAR: dict[str, tuple[str, ...]] = {
    "GotoLocation": ("R",),
    "OpenObject": ("R",),
    "CloseObject": ("R",),
    "PickupObject": ("O", "R"),
    "PutObject": ("O", "R"),
    "ToggleObject": ("O",),
    "SliceObject": ("O",),
    "HeatObject": ("O", "Microwave"),
    "CoolObject": ("O", "Fridge"),
    "CleanObject": ("O", "SinkBasin"),
    "End": (),
}


#: What SliceObject needs in hand (ALFRED's knives).
SLICERS = ("Knife", "ButterKnife")

#: The receptacle types each knife may be put in or on: ALFRED's compatibility table
#: (``gen/constants.py``, ``VAL_RECEPTACLE_OBJECTS``), the one the simulator reads. Not the fridge, the
#: microwave, a cabinet or the garbage can: a sliced goal's knife is put down where the cut was only there.
SLICER_PLACES = {
    "Knife": frozenset({"Bowl", "CoffeeTable", "CounterTop", "DiningTable", "Drawer", "Mug", "Pan", "Plate", "Pot",
                        "SideTable", "SinkBasin"}),
    "ButterKnife": frozenset({"Bowl", "CoffeeTable", "CounterTop", "Cup", "DiningTable", "Drawer", "Mug", "Pan",
                              "Plate", "Pot", "SideTable", "SinkBasin"}),
}


def plan_names(entities: Iterable[str]) -> list[str]:
    """The entity names a plan may take as arguments, sorted: stripped, one word each."""
    return sorted({e.strip() for e in entities if e and e.strip() and " " not in e.strip()})


def admissible_plans(entities: Iterable[str]) -> list[str]:
    """Every grammatical plan whose arguments are entities of the KG (object ≠ receptacle)."""
    names = plan_names(entities)
    plans: list[str] = []
    for verb, pattern in PLAN_GRAMMAR.items():
        if not pattern:
            plans.append(verb)
        elif len(pattern) == 1:
            plans.extend(f"{verb} {x}" for x in names)
        elif pattern[1] in ("O", "R"):
            plans.extend(f"{verb} {o} {r}" for o in names for r in names if o != r)
        else:
            plans.extend(f"{verb} {o} {pattern[1]}" for o in names if o != pattern[1])
    return plans
