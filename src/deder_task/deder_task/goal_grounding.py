"""A templated goal made to agree with a human instruction's words (``ground_goal``), the goal template an
instruction reads as (``instruction_goal``), and a goal's lamp or receptacle made the one the room has
(``seen_lamp_goal``, ``seen_target_goal``). Plain logic over ``instruction``'s and ``grounding``'s readers,
no model (not in the paper; our extension).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence

from deder_task import instruction
from deder_task.goal_templates import GOAL, STATES, goal_match, normal_text, render_goal
from deder_task.grounding import LAMPS, ground_phrases, ground_task, named_objects


def instruction_goal(task: str, rationales: Sequence[str]) -> str | None:
    """The goal template a human instruction ``task`` reads as: Φ_R's goal rationale grounded on its
    words (``ground_goal``), when that is a templated goal; None for a task that is a template itself
    or a goal rationale that grounds to none."""
    if _is_template(task) or len(rationales) <= GOAL:
        return None
    goal = ground_goal(rationales[GOAL], task)
    return normal_text(goal) if goal_match(goal) is not None else None


_KNIVES = frozenset({"Knife", "ButterKnife"})


def _is_template(task: str) -> bool:
    """Whether ``task`` is a goal template, no slot of it a word that names a state: ``put chilled bowl in
    cabinet`` matches the form ``put <object> <receptacle> in <receptacle>`` but is a person's words."""
    matched = goal_match(task)
    if matched is None:
        return False
    state_words = set().union(*instruction.STATE_WORDS.values())
    return not any(matched[1].get(k) in state_words for k in ("o", "r", "m", "l"))


@functools.lru_cache(maxsize=1024)
def ground_goal(goal: str, task: str) -> str:
    """Φ_R's templated ``goal`` made to agree with what ``task``'s words say (``deder_task.instruction``).

    Each slot is Φ_R's where the words agree with it or say nothing, and the words' otherwise:
    the object, when the words do not name Φ_R's, is the first carriable type they name
    (``grounding.named_objects``: ``put a keychain in sofa`` for ``Place a newspaper on a couch`` ->
    ``put a newspaper in sofa``), and with none the goal is "" (no goal rule applies, as for free text);
    the state is the one the words name (``Put a cold egg in the microwave``: cool, not hot) or a station
    on the way implies (``instruction.station_state``), and a plain put becomes a state goal when they
    name one; a state they neither name nor imply is dropped; the receptacle, when the words put the
    object to another one last (``instruction.said_target``), is that one; a slice only when they ask for
    one; a plain put of two when they count two or name the object in the plural, and a put of two a
    plain put when they name it as one thing; a movable receptacle only when they name it. A goal of no
    template is returned as it is. Cached: asked at every step of an episode, whose
    instruction does not change and whose goal rationale seldom does."""
    matched = goal_match(goal)
    if matched is None:
        return goal
    kind, g = matched[0], dict(matched[1])
    named_types = {t.lower() for t in ground_task(task)}
    lamps = [t for t in LAMPS if t.lower() in named_types]
    if lamps and kind != "look":
        # words that name a lamp ask to look at the object under it: over ALFRED's train annotations, 2,205
        # of the 2,221 that name one are look goals (16 of the 18,774 others); "the lamp" names either kind,
        # read as the more frequent DeskLamp (1,236 look annotations, against 969 with a FloorLamp) until
        # the room shows its lamp (``seen_lamp_goal``)
        kind, g = "look", {"o": g["o"], "sl": g.get("sl"), "l": "desklamp"}
    if kind == "look" and len(lamps) == 1:
        g["l"] = lamps[0].lower()  # one kind named alone: 124 of 124 such ALFRED train annotations
    if kind == "movable" and g["o"] not in named_types and g.get("m") in named_types and \
            [t.lower() for t in named_objects(task) if t.lower() not in {g.get("r"), g.get("l")}] == [g["m"]]:
        # the words carry Φ_R's movable receptacle alone (``put a plate of lettuce in diningtable`` for
        # ``Put a clean plate on the counter``): it is the object of a plain goal
        kind, g["o"], g["m"] = "simple", g["m"], None
    if g["o"] not in named_types:
        others = {g.get(k) for k in ("r", "m", "l")}
        candidates = [t.lower() for t in named_objects(task) if t.lower() not in others]
        if not candidates:
            return ""
        g["o"] = candidates[0]
    if g["o"] in {"knife", "butterknife"} and all(set(c) == _KNIVES for _, _, c in ground_phrases(task)
                                                  if _KNIVES & set(c)):
        # a bare "knife": ALFRED's ButterKnife more often than its Knife (the train annotations of a knife goal
        # that say only "knife": 372 against 295), and Φ_R's pick between the two is a guess (kitchens hold both)
        g["o"] = "butterknife"
    if kind == "movable" and g.get("m") not in named_types:
        # a movable receptacle the words do not name: 490 of ALFRED train's 3,244 movable-goal annotations
        # do not name theirs, against 17,781 annotations of the other goals (and ALFWorld has none)
        kind, g["m"] = "simple", None
    if kind == "two" and instruction.says_one(task, g["o"]):
        kind = "simple"
    named = instruction.said_states(task)
    if kind == "two" and len(named) == 1 and not instruction.says_two(task, g["o"]):
        kind = "simple"  # a state named and two not counted: no ALFRED goal of two has a state
    if named:
        state = next(iter(named)) if len(named) == 1 else None  # two named: Φ_R's
    else:
        state = instruction.station_state(task, g["o"])
    if state is not None and kind in ("state", "simple"):
        kind, g["s"] = "state", state
    elif not named and kind == "state":
        # a state the words neither name nor imply is Φ_R's guess: over ALFRED's train annotations, 952 of
        # the 8,729 state goals name no state, against 12,121 of the 12,296 others; a put of two (no
        # ALFRED goal of two has a state) follows below when the words count two
        kind, g["s"] = "simple", None
    target = instruction.said_target(task, STATES.get(g.get("s") or ""), g["o"])
    if g.get("r") and target and g["r"] not in {t.lower() for t in target}:
        g["r"] = target[0].lower()
    if g.get("sl") and not instruction.says_slice(task):
        g["sl"] = None
    if kind == "simple" and instruction.says_two(task, g["o"]):
        kind = "two"
    grounded = render_goal(kind, g)
    return goal if _slots(goal_match(grounded)) == _slots(matched) else grounded


def seen_lamp_goal(goal: str, instruction: str, seen_types: Iterable[str]) -> str | None:
    """A look goal whose lamp ``instruction``'s words leave open, made to name the lamp the agent has seen.

    People write "the lamp" or "the light" for ALFRED's DeskLamp and FloorLamp alike, so the lamp of a
    goal read from such words (``instruction_goal``) is Φ_R's guess, and a room has the one kind or the
    other. When ``goal`` is a look goal, ``instruction`` does not name its lamp alone, and ``seen_types``
    (the KG's entity types) hold exactly one lamp type and not the goal's, returns the goal with that lamp:
    ``look at alarmclock under the floorlamp`` for ``look at the clock under the lamp``, with a DeskLamp
    seen -> ``look at alarmclock under the desklamp``. None otherwise: a templated task names its lamp
    alone and is never changed."""
    matched = goal_match(goal)
    if matched is None or matched[0] != "look":
        return None
    g = dict(matched[1])
    said = [t.lower() for t in ground_task(instruction) if t in LAMPS]
    seen = {t.lower() for t in seen_types if t in LAMPS}
    if said == [g["l"]] or g["l"] in seen or len(seen) != 1:
        return None
    return render_goal("look", {**g, "l": seen.pop()})


def seen_target_goal(goal: str, task: str, seen_types: Iterable[str]) -> str | None:
    """A goal whose receptacle the words of ``task`` name ambiguously, made to name the one the room has.

    ``the table`` is a DiningTable, a SideTable, a CoffeeTable or a Desk (``grounding.ALIASES``), and the goal
    read from such words (``instruction_goal``) takes Φ_R's pick or the most frequent. ALFWorld's first
    observation lists the room's receptacles, so the KG knows which of them the room holds. When the
    words' target (``instruction.said_target``) has several candidates, the goal's receptacle is one of
    them but not in ``seen_types`` (the KG's entity types), and exactly one candidate is, returns the goal
    with that one: ``put a hot mug in diningtable`` for ``Put a heated mug down on a table`` in a room with
    a side table and no dining table -> ``put a hot mug in sidetable``. None otherwise: a templated task
    names its receptacle alone and is never changed."""
    matched = goal_match(goal)
    if matched is None or not matched[1].get("r"):
        return None
    kind, g = matched[0], dict(matched[1])
    target = instruction.said_target(task, STATES.get(g.get("s") or ""), g["o"]) or ()
    candidates = {t.lower() for t in target}
    seen = candidates & {t.lower() for t in seen_types}
    if len(candidates) < 2 or g["r"] not in candidates or g["r"] in seen or len(seen) != 1:
        return None
    return render_goal(kind, {**g, "r": seen.pop()})


def _slots(matched: tuple[str, dict[str, str]] | None) -> tuple | None:
    """A match's kind and slots, with the spellings of one goal made the same (``heat``: hot)."""
    if matched is None:
        return None
    kind, g = matched
    return kind, g["o"], g.get("r"), g.get("m"), g.get("l"), STATES.get(g.get("s") or ""), bool(g.get("sl"))
