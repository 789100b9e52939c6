"""KG node names: ALFWorld display names (``alarmclock 2``) -> ALFRED CamelCase instances (``AlarmClock 2``).

Triples are stored at the instance level, because contradictions are per instance (``apple 1`` moved to
the fridge while ``apple 2`` stays on the counter); the retriever renders them at the type level
(``AlarmClock``), the level of the planner's plans. The CamelCase spelling comes from ALFRED's own type
list, read at run time from the ``alfworld`` wheel's ``gen/constants.py`` (``OBJECTS_WSLICED``); a type the
list lacks keeps its display spelling with the first letter upper-cased, so unknown names never fail.
"""

from __future__ import annotations

import functools
import re

# ALFRED's openable receptacle classes (alfworld gen/constants.py OPENABLE_CLASS_LIST): objects are
# "In" these and "On" every other receptacle, whatever preposition the engine's text uses.
_FALLBACK_OPENABLE = ("Fridge", "Cabinet", "Microwave", "Drawer", "Safe", "Box")
_INSTANCE = re.compile(r"^(?P<type>[A-Za-z]+) (?P<num>\d+)$")


@functools.cache
def _alfred_tables() -> tuple[dict[str, str], frozenset[str]]:
    """(lower-case -> CamelCase type, openable CamelCase types), from the alfworld wheel when installed."""
    try:
        from alfworld.gen import constants  # a plain-data module: no simulator, no torch

        types = list(constants.OBJECTS_WSLICED)
        openable = frozenset(constants.OPENABLE_CLASS_LIST)
    except (ImportError, AttributeError):
        types, openable = list(_FALLBACK_OPENABLE), frozenset(_FALLBACK_OPENABLE)
    return {t.lower(): t for t in types}, openable


def camel_type(display_type: str) -> str:
    """``alarmclock`` -> ``AlarmClock``; already-CamelCase input is kept; unknown types get a capital first letter."""
    low = display_type.strip().lower()
    known = _alfred_tables()[0].get(low)
    if known is not None:
        return known
    word = display_type.strip()
    return word[:1].upper() + word[1:] if word else word


def node_name(display_name: str) -> str:
    """``alarmclock 2`` -> ``AlarmClock 2`` (an instance node); a bare type name maps to its CamelCase type."""
    text = " ".join(display_name.split())
    match = _INSTANCE.match(text)
    if match is None:
        return camel_type(text)
    return f"{camel_type(match['type'])} {match['num']}"


@functools.lru_cache(maxsize=8192)  # U, V and the affordance ask for the same few names thousands of times a step
def type_of(node: str) -> str:
    """The type part of an instance node: ``AlarmClock 2`` -> ``AlarmClock``; other nodes are returned unchanged."""
    match = _INSTANCE.match(node)
    return match["type"] if match else node


def is_instance(node: str) -> bool:
    """Whether ``node`` names an object/receptacle instance (``Type N``)."""
    return _INSTANCE.match(node) is not None


def location_relation(receptacle: str) -> str:
    """``In`` for openable receptacle types (Fridge, Drawer, ...), else ``On``."""
    return "In" if type_of(receptacle) in _alfred_tables()[1] else "On"
