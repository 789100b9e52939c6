"""ALFWorld observation text -> structured events, one per sentence form the engine (or simulator) emits.

Forms covered are the real TextWorld-ALFRED engine's (``alfworld/data/alfred.twl2`` feedback rules, as
seen in ``data/alfworld/transcripts/``): the welcome banner, the room overview, ``Your task is to: ...``,
``You arrive at ...``, ``On the R, you see ...``, ``The R is closed.``, ``The R is open. In it, you see
...``, open/close, pick up, put/move, heat/cool/clean, slice, turn on/off, inventory, look (``You are
facing ...``), examine (``This is a hot apple.``), ``Nothing happens.`` and the simulator's ``You end
the episode.``. Text that fits no form is returned as an ``unparsed`` event, never an exception.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from deder_kg_node.names import node_name

_N = r"[A-Za-z]+ \d+"  # a display name: ``alarmclock 2``, ``sinkbasin 1``, ``loc 14``
_ITEM = rf"(?:(?:a|an|the|some) )?{_N}(?: \(it is (?:open|closed)\))?"
_LIST = rf"nothing|{_ITEM}(?:,? (?:and )?{_ITEM})*"
_ITEM_RE = re.compile(rf"(?:(?:a|an|the|some) )?(?P<name>{_N})(?: \(it is (?P<state>open|closed)\))?")


@dataclass(frozen=True)
class Event:
    """One fact-bearing sentence: ``kind`` plus the (CamelCase instance) names it mentions."""

    kind: str
    subject: str = ""
    obj: str = ""
    items: tuple[str, ...] = field(default_factory=tuple)
    value: str = ""


def _items(text: str | None) -> tuple[str, ...]:
    if not text or text == "nothing":
        return ()
    return tuple(node_name(m["name"]) for m in _ITEM_RE.finditer(text))


def _states(text: str | None) -> tuple[tuple[str, str], ...]:
    """(item, Open/Closed) for room-overview entries that carry ``(it is open)``."""
    if not text:
        return ()
    return tuple((node_name(m["name"]), m["state"].title()) for m in _ITEM_RE.finditer(text) if m["state"])


def _examined_states(words: str) -> tuple[str, ...]:
    """``hot and clean sliced`` -> (Hot, Clean, Sliced); ``hot/cold`` is the engine's heated-and-cooled case."""
    states: list[str] = []
    for word in re.split(r"[ /]", words):
        state = {"hot": "Hot", "cool": "Cool", "cold": "Cool", "clean": "Clean", "sliced": "Sliced"}.get(word)
        if state and state not in states:
            states.append(state)
    return tuple(states)


# (compiled pattern, builder) pairs, tried in order at the start of the remaining text.
_FORMS: list[tuple[re.Pattern[str], object]] = []


def _form(pattern: str):
    def register(builder):
        _FORMS.append((re.compile(pattern), builder))
        return builder

    return register


@_form(r"-= Welcome to TextWorld, ALFRED! =-")
def _banner(m: re.Match[str]) -> list[Event]:
    return []


@_form(rf"You are in the middle of a room\.(?: Looking quickly around you, you see (?P<list>{_LIST})\.)?")
def _room(m: re.Match[str]) -> list[Event]:
    events = [Event("room", items=_items(m["list"]))]
    events += [Event("state", subject=name, value=state) for name, state in _states(m["list"])]
    return events


@_form(r"Your task is to: (?P<task>[^\n]+?)\.?\s*(?:\n|$)")
def _task(m: re.Match[str]) -> list[Event]:
    return [Event("task", value=m["task"].strip())]


@_form(rf"You arrive at (?:the )?(?P<where>{_N})\.")
def _arrive(m: re.Match[str]) -> list[Event]:
    where = m["where"]
    # The transcripts' engine names locations (``loc 14``); newer ALFWorld names the receptacle.
    return [Event("arrive", obj="" if where.startswith("loc ") else node_name(where))]


@_form(rf"(?:On|In) the (?P<r>{_N}), you see (?P<list>{_LIST})\.")
def _on_list(m: re.Match[str]) -> list[Event]:
    return [Event("contents", subject=node_name(m["r"]), items=_items(m["list"]))]


@_form(rf"The (?P<r>{_N}) is closed\.")
def _closed(m: re.Match[str]) -> list[Event]:
    return [Event("state", subject=node_name(m["r"]), value="Closed")]


@_form(rf"The (?P<r>{_N}) is open\. In it, you see (?P<list>{_LIST})\.")
def _open_list(m: re.Match[str]) -> list[Event]:
    r = node_name(m["r"])
    return [Event("state", subject=r, value="Open"), Event("contents", subject=r, items=_items(m["list"]))]


@_form(rf"You open the (?P<r>{_N})\.")
def _open(m: re.Match[str]) -> list[Event]:
    return [Event("state", subject=node_name(m["r"]), value="Open")]


@_form(rf"You close the (?P<r>{_N})\.")
def _close(m: re.Match[str]) -> list[Event]:
    return [Event("state", subject=node_name(m["r"]), value="Closed")]


@_form(rf"(?:\w+: )?You pick up the (?P<o>{_N})(?: from the (?P<r>{_N}))?\.")
def _pickup(m: re.Match[str]) -> list[Event]:
    return [Event("pickup", subject=node_name(m["o"]), obj=node_name(m["r"]) if m["r"] else "")]


@_form(rf"(?:\w+: )?You (?:put|move) the (?P<o>{_N}) (?:in/on|in|on|to) the (?P<r>{_N})\.")
def _put(m: re.Match[str]) -> list[Event]:
    return [Event("put", subject=node_name(m["o"]), obj=node_name(m["r"]))]


@_form(rf"You (?P<verb>heat|cool|clean) the (?P<o>{_N}) using the (?P<r>{_N})\.")
def _transform(m: re.Match[str]) -> list[Event]:
    state = {"heat": "Hot", "cool": "Cool", "clean": "Clean"}[m["verb"]]
    return [Event("transform", subject=node_name(m["o"]), obj=node_name(m["r"]), value=state)]


@_form(rf"You slice(?:d)? (?:the )?(?P<o>{_N}) with the (?P<k>{_N})\.?")
def _slice(m: re.Match[str]) -> list[Event]:
    return [Event("transform", subject=node_name(m["o"]), obj=node_name(m["k"]), value="Sliced")]


@_form(rf"You turn (?P<state>on|off) the (?P<o>{_N})\.")
def _toggle(m: re.Match[str]) -> list[Event]:
    return [Event("state", subject=node_name(m["o"]), value=m["state"].title())]


@_form(rf"You are carrying: (?P<list>{_LIST})\.?")
def _carrying(m: re.Match[str]) -> list[Event]:
    return [Event("carrying", items=_items(m["list"]))]


@_form(r"You are not carrying anything\.")
def _empty_handed(m: re.Match[str]) -> list[Event]:
    return [Event("carrying")]


@_form(rf"You are facing the (?P<r>{_N})(?:,? (?:and )?(?:the )?{_N})*\. Next to it, you see (?P<list>{_LIST})\.")
def _facing(m: re.Match[str]) -> list[Event]:
    return [Event("arrive", obj=node_name(m["r"]))]


@_form(rf"This is a (?P<states>[a-z/ ]+?) (?P<o>{_N})\.(?: In it, you see (?P<list>{_LIST})\.)?")
def _examine(m: re.Match[str]) -> list[Event]:
    o = node_name(m["o"])
    events = [Event("state", subject=o, value=s) for s in _examined_states(m["states"])]
    if m["list"] is not None:
        events.append(Event("contents", subject=o, items=_items(m["list"])))
    return events


@_form(rf"This (?P<o>{_N}) is (?P<state>on|off)\.")
def _toggled(m: re.Match[str]) -> list[Event]:
    return [Event("state", subject=node_name(m["o"]), value=m["state"].title())]


@_form(rf"There's nothing special about (?P<o>{_N})\.")
def _nothing_special(m: re.Match[str]) -> list[Event]:
    return []


@_form(rf"You don't see any switch on the (?P<o>{_N})\.")
def _no_switch(m: re.Match[str]) -> list[Event]:
    return [Event("failed")]


@_form(r"You end the episode\.")
def _end(m: re.Match[str]) -> list[Event]:
    return []


@_form(r"Nothing happens\.")
def _nothing(m: re.Match[str]) -> list[Event]:
    return [Event("failed")]


_SENTENCE_END = re.compile(r"[.!?](?:\s|$)|\n")


def parse_observation(text: str) -> list[Event]:
    """All events in ``text``, in order; a sentence no form matches becomes ``Event("unparsed", value=...)``."""
    if not isinstance(text, str):
        return [Event("unparsed", value=f"<{type(text).__name__}>")]
    events: list[Event] = []
    pos, end = 0, len(text)
    while pos < end:
        while pos < end and text[pos].isspace():
            pos += 1
        if pos >= end:
            break
        for pattern, builder in _FORMS:
            match = pattern.match(text, pos)
            if match and match.end() > pos:
                events.extend(builder(match))  # type: ignore[operator]
                pos = match.end()
                break
        else:
            stop = _SENTENCE_END.search(text, pos)
            cut = stop.end() if stop else end
            events.append(Event("unparsed", value=text[pos:cut].strip()[:200]))
            pos = cut
    return events
