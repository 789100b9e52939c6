"""U(g_{t-1}, a_{t-1}, o_t) -> g_t: fold one observation and the last action into the embodied KG.

Rules (each mirrors what the engine's text guarantees):
- A listing of a receptacle's contents (arriving at it, opening it, examining it) is complete: objects the
  KG placed there but the listing lacks have moved and lose that triple; each listed object loses any
  other location and is no longer held. An empty listing records ``(R, Is, Empty)``.
- ``Is`` states come in exclusive groups (Open/Closed, On/Off, Hot/Cool): a new one replaces its rival.
  A closed receptacle keeps its remembered contents (closing hides them, it does not move them).
- Picking up moves the object into the hand: ``(Agent, Holding, o)`` replaces every location of o.
  Putting removes the hand triple and places o ``In`` (openable) or ``On`` (other) the receptacle.
- ``(Agent, At, R)`` is functional: arriving somewhere replaces it; the room overview clears it.
- Experience: a successful a_{t-1} adds ``(Agent, Did, <plan>)``; ``Nothing happens.`` adds
  ``(Agent, Failed, <plan>)``. Repeats raise the triple's count instead of adding copies.
- An observation stating the task (``Your task is to: ...``) starts a new episode: the KG is cleared.
"""

from __future__ import annotations

from deder_kg_node.actions import command_to_plan
from deder_kg_node.graph import AGENT, ROOM, EmbodiedKG
from deder_kg_node.names import location_relation, node_name
from deder_kg_node.parsing import Event, parse_observation

LOCATION_RELATIONS = ("In", "On")
# Mutually exclusive values of ``Is``; states outside any group (Clean, Sliced, Empty) accumulate.
_EXCLUSIVE = ({"Open", "Closed"}, {"On", "Off"}, {"Hot", "Cool"})


def set_task(kg: EmbodiedKG, task: str) -> None:
    """Record the task description h as ``(Agent, Task, h)`` (one task per episode)."""
    task = " ".join(task.split()).rstrip(".")
    if task:
        kg.replace(AGENT, "Task", task)


def _locations(kg: EmbodiedKG, obj: str) -> list[tuple[str, str]]:
    return [(rel, r) for rel in LOCATION_RELATIONS for r in kg.objects(obj, rel)]


def _place(kg: EmbodiedKG, obj: str, receptacle: str) -> None:
    """Put ``obj`` at ``receptacle`` as its only location, out of the agent's hand."""
    rel = location_relation(receptacle)
    for old_rel, old in _locations(kg, obj):
        if (old_rel, old) != (rel, receptacle):
            kg.remove(obj, old_rel, old)
            kg.stats["contradicted"] += 1
    if kg.remove(AGENT, "Holding", obj):
        kg.stats["contradicted"] += 1
    kg.remove(receptacle, "Is", "Empty")
    kg.add(obj, rel, receptacle)


def _set_state(kg: EmbodiedKG, subject: str, state: str) -> None:
    for group in _EXCLUSIVE:
        if state in group:
            for rival in group - {state}:
                if kg.remove(subject, "Is", rival):
                    kg.stats["contradicted"] += 1
    kg.add(subject, "Is", state)


def _contents(kg: EmbodiedKG, receptacle: str, items: tuple[str, ...]) -> None:
    listed = set(items)
    for rel in LOCATION_RELATIONS:
        for obj in kg.subjects(rel, receptacle):
            if obj not in listed:
                kg.remove(obj, rel, receptacle)  # it moved while we were not looking
                kg.stats["contradicted"] += 1
    for obj in items:
        _place(kg, obj, receptacle)
    if items:
        kg.remove(receptacle, "Is", "Empty")
    else:
        kg.add(receptacle, "Is", "Empty")


def _apply(kg: EmbodiedKG, event: Event, arrived_at: str) -> None:
    kind = event.kind
    if kind == "room":
        for r in event.items:
            kg.add(ROOM, "Has", r)
        for at in kg.objects(AGENT, "At"):
            kg.remove(AGENT, "At", at)
    elif kind == "task":
        set_task(kg, event.value)
    elif kind == "arrive":
        target = event.obj or arrived_at
        if target:
            kg.replace(AGENT, "At", target)
    elif kind == "contents":
        _contents(kg, event.subject, event.items)
    elif kind == "state":
        _set_state(kg, event.subject, event.value)
    elif kind == "pickup":
        for rel, r in _locations(kg, event.subject):
            kg.remove(event.subject, rel, r)
        kg.replace(AGENT, "Holding", event.subject)
    elif kind == "put":
        kg.remove(AGENT, "Holding", event.subject)  # the action itself, not a contradiction
        _place(kg, event.subject, event.obj)
    elif kind == "transform":
        _set_state(kg, event.subject, event.value)
    elif kind == "carrying":
        for held in kg.objects(AGENT, "Holding"):
            if held not in event.items:
                kg.remove(AGENT, "Holding", held)
        for held in event.items:
            kg.replace(AGENT, "Holding", held)


def _arrival_target(last_action: str | None, events: list[Event]) -> str:
    """Where a ``You arrive at loc N.`` took us: the receptacle the text describes, else the go-to target."""
    for event in events:
        if event.kind in ("contents", "state") and event.subject:
            return event.subject
    if last_action and last_action.strip().lower().startswith("go to "):
        return node_name(last_action.strip()[6:])
    return ""


def update_graph(kg: EmbodiedKG, last_action: str | None, observation: str) -> EmbodiedKG:
    """U: apply o_t (and a_{t-1}) to ``kg`` in place and return it; unknown text is counted, never raised."""
    return apply_events(kg, last_action, parse_observation(observation))


def apply_events(kg: EmbodiedKG, last_action: str | None, events: list[Event]) -> EmbodiedKG:
    """U on an observation already parsed by ``parse_observation`` (callers that also read the events)."""
    new_episode = any(e.kind == "task" for e in events)
    if new_episode:
        kg.reset()
    else:
        kg.step += 1
    arrived_at = _arrival_target(last_action, events) if any(e.kind == "arrive" for e in events) else ""
    for event in events:
        if event.kind == "unparsed":
            kg.stats["unparsed"] += 1
            continue
        kg.stats["parsed"] += 1
        if event.kind != "failed":
            _apply(kg, event, arrived_at)
    plan = None if new_episode else command_to_plan(last_action)  # a_{t-1} of another episode
    if plan is not None:
        failed = any(e.kind == "failed" for e in events)
        kg.add(AGENT, "Failed" if failed else "Did", plan)
    return kg
