"""ALFWorld's goal templates and what each asks for: the patterns a goal text is matched against, the
conditions of a templated goal (in ``end_checks.achieved_subgoals``' words), what it has the agent pick up
(``goal_objects``) and where each goes (``goal_places``), and a goal written back from its slots
(``render_goal``). Plain logic, no rclpy.

The templates are ``alfworld/agents/environment/goal_library``'s ``templates``, plain and sliced, the ones
``deder_training.sim.procgen`` writes: ``heat some egg and put it in countertop`` needs ``Egg Is Hot`` and
``Egg In/On CounterTop``; ``put two X in Y`` a count of at least two (``X On Y x2``); a movable receptacle
``X In M`` and ``M In Y``; ``look at X under the L`` ``Agent Holding X``, ``L Is On`` and L at the agent's
receptacle (ALFWorld's goal wants the lamp where the agent stands); a sliced object also ``X Is Sliced``.
A goal text that matches no template (a blanked slot, free text) has no conditions (None).
"""

from __future__ import annotations

import re

from deder_msgs_py.plans import SLICERS
from deder_msgs_py.prompts import QUERY_NAMES

GOAL = QUERY_NAMES.index("goal")
SUBGOAL = QUERY_NAMES.index("subgoal")
STATES = {"clean": "clean", "heat": "hot", "hot": "hot", "cool": "cool"}

# ALFWorld's goal templates as patterns over the normalised goal text, the more specific first (``put a hot
# x in y`` before ``put a x in y``; ``put sliced x in y`` before the movable ``put x m in y``). Named
# groups: o object, r receptacle, m movable receptacle, l lamp, s a state word, sl "sliced"/"slice of".
_GOALS: tuple[tuple[str, re.Pattern[str]], ...] = tuple((kind, re.compile(pattern)) for kind, pattern in (
    ("two", r"put two (?P<sl>sliced )?(?P<o>\S+) in (?P<r>\S+)"),
    ("two", r"find two (?P<sl>sliced )?(?P<o>\S+) and put them in (?P<r>\S+)"),
    ("look", r"look at (?P<sl>sliced )?(?P<o>\S+) under the (?P<l>\S+)"),
    ("look", r"examine the (?P<sl>sliced )?(?P<o>\S+) with the (?P<l>\S+)"),
    ("state", r"put a (?P<s>clean|hot|cool) (?P<sl>slice of )?(?P<o>\S+) in (?P<r>\S+)"),
    ("state", r"(?P<s>clean|heat|cool) some (?P<sl>sliced )?(?P<o>\S+) and put it in (?P<r>\S+)"),
    ("movable", r"put (?P<sl>sliced )?(?P<o>\S+) in a (?P<m>\S+) and then put them in (?P<r>\S+)"),
    ("movable", r"put a (?P<m>\S+) of (?P<sl>sliced )?(?P<o>\S+) in (?P<r>\S+)"),
    ("simple", r"put (?:a|some) (?P<o>\S+) (?:in|on) (?P<r>\S+)"),
    ("simple", r"(?P<sl>slice) (?P<o>\S+) and put in (?P<r>\S+)"),
    ("simple", r"put (?P<sl>sliced )(?P<o>\S+) in (?P<r>\S+)"),
    ("movable", r"put (?P<sl>sliced )?(?P<o>\S+) (?P<m>\S+) in (?P<r>\S+)"),
))


def normal_text(text: str) -> str:
    """``text`` lower case, its whitespace one space, without a final full stop."""
    return " ".join(str(text).lower().split()).rstrip(".").strip()


def goal_match(goal: str) -> tuple[str, dict[str, str]] | None:
    """(kind, named groups) of the first goal template ``goal`` matches, or None."""
    text = normal_text(goal)
    for kind, pattern in _GOALS:
        found = pattern.fullmatch(text)
        if found is not None:
            return kind, found.groupdict()
    return None


def goal_conditions(goal: str) -> frozenset[str] | None:
    """The conditions (in ``end_checks.achieved_subgoals``' words) of a templated goal text, or None for any other
    text: ``heat some egg and put it in countertop`` -> {``egg is hot``, ``put egg in countertop``}."""
    matched = goal_match(goal)
    if matched is None:
        return None
    kind, g = matched
    o = g["o"]
    needs = {f"{o} is sliced"} if g.get("sl") else set()
    if kind == "two":
        needs.add(f"put two {o} in {g['r']}")
    elif kind == "look":
        needs |= {f"holding {o}", f"turn on {g['l']}", f"near {g['l']}"}  # ALFWorld: the lamp where the agent is
    elif kind == "state":
        needs |= {f"{o} is {STATES[g['s']]}", f"put {o} in {g['r']}"}
    elif kind == "movable":
        needs |= {f"put {o} in {g['m']}", f"put {g['m']} in {g['r']}"}
    else:
        needs.add(f"put {o} in {g['r']}")
    return frozenset(needs)


def goal_objects(goal: str) -> frozenset[str] | None:
    """What a templated goal has the agent pick up, lower case: the object, the movable receptacle, and
    for a sliced goal the slicers (``SLICERS``); None for a goal text that matches no template."""
    matched = goal_match(goal)
    return None if matched is None else slot_objects(matched[1])


def slot_objects(g: dict[str, str]) -> frozenset[str]:
    """What the agent picks up for the slots ``g`` of a goal (``goal_objects``)."""
    return frozenset({g["o"], *([g["m"]] if g.get("m") else []), *(k.lower() for k in SLICERS if g.get("sl"))})


def goal_places(goal: str) -> dict[str, frozenset[str]] | None:
    """Where a templated goal has the agent put what it carries, lower case: the object into the movable
    receptacle (movable goals) or the target, the movable receptacle into the target, and the object of
    a ``look at`` goal nowhere; None for a goal text that matches no template."""
    matched = goal_match(goal)
    return None if matched is None else slot_places(*matched)


def slot_places(kind: str, g: dict[str, str]) -> dict[str, frozenset[str]]:
    """Where each thing goes for a goal of ``kind`` with the slots ``g`` (``goal_places``)."""
    if kind == "look":
        return {g["o"]: frozenset()}
    if kind == "movable":
        return {g["o"]: frozenset({g["m"]}), g["m"]: frozenset({g["r"]})}
    return {g["o"]: frozenset({g["r"]})}


def render_goal(kind: str, g: dict[str, str | None]) -> str:
    """The goal text of ``kind`` with the slots ``g`` (``goal_match``'s groups), in the first form
    ``_GOALS`` lists for it: ("state", o=egg, s=hot, r=fridge) -> ``put a hot egg in fridge``."""
    sliced = "sliced " if g.get("sl") else ""
    if kind == "two":
        return f"put two {sliced}{g['o']} in {g['r']}"
    if kind == "look":
        return f"look at {sliced}{g['o']} under the {g['l']}"
    if kind == "state":
        return f"put a {STATES[g['s']]} {'slice of ' if g.get('sl') else ''}{g['o']} in {g['r']}"
    if kind == "movable":
        return f"put {sliced}{g['o']} in a {g['m']} and then put them in {g['r']}"
    return f"put {sliced}{g['o']} in {g['r']}" if sliced else f"put a {g['o']} in {g['r']}"
