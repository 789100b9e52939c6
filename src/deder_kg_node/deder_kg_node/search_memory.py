"""The search memory of the no-progress guard (not in the paper; our extension, session 18).

``GotoLocation R`` grounds to an instance of R the agent has not looked into, while there is one (the
simulator's rule, as ALFWorld's own expert searches). Once the agent has looked into every other R, the
plan can only take it back to one of them, and that is worth a step only for what is there: an object
the task names (the apple it wants, the lamp, a knife to slice with), or, while it carries something, R
itself when the task names it (the receptacle to put into) or when R is a station to heat, cool or
clean what is held. Any other return repeats a search that already failed; such returns took a
large share of the steps of the episodes the session-17 default policies lost; the expert's
one return of that kind, a knife carried back to the table it came from, is let through: with a
slicer in hand any return is allowed (figures in docs/RESULTS.md, session 18).

Plain logic on triples (instance level, as stored); :class:`deder_kg_node.episode.EpisodeKG` keeps the
set of receptacles looked into and adds these plans to the guard's ``futile`` set.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Iterable, Sequence

from deder_msgs_py.plans import PLAN_GRAMMAR, SLICERS
from deder_task.grounding import ground_task

from deder_kg_node.names import type_of

#: The receptacles Table A.6's Heat/Cool/Clean plans name (their fixed second argument).
STATIONS = frozenset(args[1] for args in PLAN_GRAMMAR.values() if len(args) == 2 and args[1] not in ("O", "R"))
_SLICING = re.compile(r"\b(slice[sd]?|slicing|cut|chop(ped)?)\b", re.IGNORECASE)


def task_types(task: str) -> frozenset[str]:
    """The KG types a task makes worth going back for: the ones its words name
    (``deder_task.grounding.ground_task``), and the slicers when it asks for a slice."""
    named = set(ground_task(task))
    if _SLICING.search(task):
        named.update(SLICERS)
    return frozenset(named)


def looked_into(triples: Iterable[Sequence[str]]) -> set[str]:
    """The receptacle instances the agent stands at and can see into now (not closed)."""
    triples = list(triples)
    closed = {s for s, r, o in triples if r == "Is" and o == "Closed"}
    return {o for s, r, o in triples if s == "Agent" and r == "At" and o not in closed}


def needless_revisits(triples: Sequence[Sequence[str]], explored: Collection[str], named: Collection[str]) -> set[str]:
    """The ``GotoLocation R`` plans that can only repeat a search: every instance of R other than the one
    the agent stands at is in ``explored``, no object of a ``named`` type is in or on those instances,
    and, while the agent holds something, R is neither in ``named`` nor a station. Holding a slicer
    (which it may carry back anywhere) rules nothing out."""
    at = {o for s, r, o in triples if s == "Agent" and r == "At"}
    held = {type_of(o) for s, r, o in triples if s == "Agent" and r == "Holding"}
    if held & set(SLICERS):
        return set()
    instances: dict[str, set[str]] = {}  # receptacle type -> its instances other than the one here
    room_types = set()
    for s, r, o in triples:
        if s == "Room" and r == "Has":
            room_types.add(type_of(o))
            if o not in at:
                instances.setdefault(type_of(o), set()).add(o)
    if held and not set(named) & room_types:
        return set()  # carrying something for a task that names no receptacle here: any place may be the one
    wanted_at = {o for s, r, o in triples if r in ("In", "On") and s != "Agent" and type_of(s) in named}
    out = set()
    for rtype, places in instances.items():
        if held and (rtype in named or rtype in STATIONS):  # where it goes, or where its state changes
            continue
        if places <= set(explored) and not places & wanted_at:
            out.add(f"GotoLocation {rtype}")
    return out
