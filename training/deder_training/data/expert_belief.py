"""What the expert knows: a belief state built ONLY from ALFWorld-style observation text.

The parser reads the real engine's sentences (``You arrive at loc 14. On the desk 1, you see ...``,
``The fridge 1 is closed.``, ``You open the fridge 1. The fridge 1 is open. In it, you see ...``,
``You pick up the X from the Y.``, ``You put the X in/on the Y.``, ``You heat the X using the Y.``,
``You turn on the Z.``, ``Nothing happens.``); hidden simulator state is never read.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

_ITEM = re.compile(r"^(?:a|an)\s+(.+?)\s*$")
_NAME = re.compile(r"[a-z]+ \d+")


def split_names(listing: str) -> list[str]:
    """``a bed 2, a desk 1, and a sidetable 1`` -> ``['bed 2', 'desk 1', 'sidetable 1']``."""
    listing = listing.strip().rstrip(".")
    if not listing or listing == "nothing":
        return []
    names = []
    for part in re.split(r",\s*(?:and\s+)?|\s+and\s+", listing):
        m = _ITEM.match(part.strip())
        text = m.group(1) if m else part.strip()
        if _NAME.fullmatch(text):
            names.append(text)
    return names


def name_type(name: str) -> str:
    """The display type of a display name (``drawer 11`` -> ``drawer``)."""
    return name.rsplit(" ", 1)[0]


@dataclass
class Belief:
    """The agent's memory of the room, updated from each observation."""

    receptacles: list[str] = field(default_factory=list)  # display names from the room description
    location: str = ""  # the receptacle the agent stands at, "" in the middle of the room
    contents: dict[str, set[str]] = field(default_factory=dict)  # receptacle -> objects seen in/on it
    closed: dict[str, bool] = field(default_factory=dict)  # receptacle -> last seen closed
    visited: set[str] = field(default_factory=set)  # receptacles whose inside the agent has seen
    holding: str = ""
    heated: set[str] = field(default_factory=set)
    cooled: set[str] = field(default_factory=set)
    cleaned: set[str] = field(default_factory=set)
    sliced: set[str] = field(default_factory=set)
    lamps_on: set[str] = field(default_factory=set)
    inside: dict[str, set[str]] = field(default_factory=dict)  # movable container -> what the agent put in it
    last_failed: bool = False

    def where_is(self, obj: str) -> str:
        """The receptacle an object was last seen in/on, or ''."""
        for recep, objs in self.contents.items():
            if obj in objs:
                return recep
        return ""

    def seen_of_type(self, obj_type: str) -> list[tuple[str, str]]:
        """Every (object, receptacle) seen whose display type is ``obj_type``, in a stable order."""
        return [(o, r) for r in self.receptacles_in_memory() for o in sorted(self.contents[r])
                if name_type(o) == obj_type]

    def receptacles_in_memory(self) -> list[str]:
        """Receptacles with remembered contents, room-description order first."""
        order = {r: i for i, r in enumerate(self.receptacles)}
        return sorted(self.contents, key=lambda r: (order.get(r, len(order)), r))

    def _see(self, recep: str, listing: str) -> None:
        """Record the full contents of ``recep`` (what the agent now sees replaces what it remembered)."""
        self.contents[recep] = set(split_names(listing))
        self.visited.add(recep)
        self.closed[recep] = False

    def update(self, observation: str) -> None:
        """Apply one observation to the belief."""
        text = observation.split("\n\nYour task is to:", 1)[0].strip()
        self.last_failed = text.startswith("Nothing happens")
        if self.last_failed:
            return
        if text.startswith("You are in the middle of a room"):
            self.receptacles = split_names(text.split("you see", 1)[1]) if "you see" in text else []
            self.location = ""
            return
        m = re.search(r"You arrive at (?:loc \d+|[a-z]+ \d+)\.", text)
        if m:
            self.location = ""
        m = re.search(r"On the ([a-z]+ \d+), you see (.*?)\.$", text)
        if m:
            self.location = m.group(1)
            self._see(m.group(1), m.group(2))
        m = re.search(r"The ([a-z]+ \d+) is closed\.", text)
        if m:
            self.location = m.group(1)
            self.closed[m.group(1)] = True
        m = re.search(r"The ([a-z]+ \d+) is open\. In it, you see (.*?)\.$", text)
        if m:
            self.location = m.group(1)
            self._see(m.group(1), m.group(2))
        m = re.match(r"You close the ([a-z]+ \d+)\.", text)
        if m:
            self.closed[m.group(1)] = True
        m = re.match(r"You pick up the ([a-z]+ \d+) from the ([a-z]+ \d+)\.", text)
        if m:
            self.holding = m.group(1)
            carried = {m.group(1)} | self.inside.get(m.group(1), set())  # a bowl's contents travel with it
            for objs in self.contents.values():  # an object may be listed at two receptacles (pan on burners)
                objs -= carried
        m = re.match(r"You put the ([a-z]+ \d+) (?:in/on|in|on) the ([a-z]+ \d+)\.", text)
        if m:
            self.holding = ""
            # Into a movable container (bowl 1): the object is listed where the container stands.
            obj, target = m.group(1), m.group(2)
            if target not in self.receptacles:
                self.inside.setdefault(target, set()).add(obj)
            dest = target if target in self.receptacles else (self.where_is(target) or self.location)
            self.contents.setdefault(dest, set()).update({obj} | self.inside.get(obj, set()))
        m = re.match(r"You (heat|cool|clean) the ([a-z]+ \d+) using the ([a-z]+ \d+)\.", text)
        if m:
            {"heat": self.heated, "cool": self.cooled, "clean": self.cleaned}[m.group(1)].add(m.group(2))
        m = re.match(r"You slice(?:d)? (?:the )?([a-z]+ \d+) with the ([a-z]+ \d+)\.", text)
        if m:
            self.sliced.add(m.group(1))
        m = re.match(r"You turn on the ([a-z]+ \d+)\.", text)
        if m:
            self.lamps_on.add(m.group(1))
