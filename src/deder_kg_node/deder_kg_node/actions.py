"""The last action a_{t-1} as a type-level plan string (paper Table A.6), whatever form it came in.

U records the agent's interaction experience as ``(Agent, Did, "PickupObject Apple CounterTop")``. The
action arrives either as a plan already (what PlannerNode publishes) or as an ALFWorld engine command
(``take apple 1 from countertop 1``, as in the transcripts); both map to the same plan string.
"""

from __future__ import annotations

import re

from deder_kg_node.names import camel_type

PLAN_VERBS = (
    "GotoLocation", "OpenObject", "CloseObject", "PickupObject", "PutObject", "ToggleObject",
    "SliceObject", "HeatObject", "CoolObject", "CleanObject", "End",
)
_VERB_BY_LOWER = {v.lower(): v for v in PLAN_VERBS}
_NAME = r"([A-Za-z]+)(?: \d+)?"  # an instance (``apple 1``) or a bare type; the number is dropped
_COMMANDS: tuple[tuple[re.Pattern[str], str], ...] = tuple(
    (re.compile(pattern + r"$"), verb)
    for pattern, verb in (
        (rf"go to {_NAME}", "GotoLocation {0}"),
        (rf"open {_NAME}", "OpenObject {0}"),
        (rf"close {_NAME}", "CloseObject {0}"),
        (rf"take {_NAME} from {_NAME}", "PickupObject {0} {1}"),
        (rf"put {_NAME} (?:in/on|in|on) {_NAME}", "PutObject {0} {1}"),
        (rf"move {_NAME} to {_NAME}", "PutObject {0} {1}"),
        (rf"use {_NAME}", "ToggleObject {0}"),
        (rf"heat {_NAME} with {_NAME}", "HeatObject {0} {1}"),
        (rf"cool {_NAME} with {_NAME}", "CoolObject {0} {1}"),
        (rf"clean {_NAME} with {_NAME}", "CleanObject {0} {1}"),
        (rf"slice {_NAME} with {_NAME}", "SliceObject {0}"),
    )
)


def command_to_plan(action: str | None) -> str | None:
    """Type-level plan for ``action`` (a plan or an engine command); None for look/inventory/examine or junk."""
    if not action or not isinstance(action, str):
        return None
    text = " ".join(action.split())
    head, _, rest = text.partition(" ")
    verb = _VERB_BY_LOWER.get(head.lower())
    if verb is not None:
        # Already a plan: canonicalise the type spelling so "pickupobject apple countertop" matches.
        args = [camel_type(a) for a in rest.split() if not a.isdigit()]
        return " ".join([verb, *args])
    low = text.lower()
    for pattern, template in _COMMANDS:
        match = pattern.match(low)
        if match:
            return template.format(*(camel_type(g) for g in match.groups()))
    return None
