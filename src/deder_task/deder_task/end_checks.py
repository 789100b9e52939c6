"""The affordance of ``End``: only once the KG shows Φ_R's sub-goal and its templated goal done. Plain
logic, no rclpy.

Two End checks, both on what Φ_R itself wrote, so they work the same for a templated goal and a human
instruction (the oracle answers the goal query with the goal's template either way, so Φ_R learns to):

* **The sub-goal.** Every task of the oracle's sub-goal vocabulary (``QUERIES``' sub-goal rationale) ends
  with one of two forms: ``put X in Y`` (an X in or on a Y) and ``turn on L`` (the lamp L on). While Φ_R
  names one of these as the current sub-goal and the step's retrieved triples do not show it (``X In Y``
  / ``X On Y``, ``L Is On``, type names compared case-blind), ``End`` is not afforded.
* **The goal.** When Φ_R's goal rationale is one of ALFWorld's goal templates (``goal_templates``), every
  condition of that goal must be shown (``goal_templates.goal_conditions``). A goal text that matches no
  template (a blanked slot, free text) is not checked.

Any other text leaves ``End`` as it was. Not in the paper: the simulator, like ALFWorld, wins an episode
the moment its goal holds, so an End written before that only ends the episode early; on a robot End is
the agent's own "done", and these checks keep it from declaring done on what it has not seen.

Checked against the expert: every End in a procedural D_exp passes both checks on the step's retrieved
subgraph (``tests/test_subgoals.py``).
"""

from __future__ import annotations

import re
from collections.abc import Collection, Iterable, Sequence

from deder_msgs_py.prompts import is_count_suffix

from deder_task.goal_templates import GOAL, SUBGOAL, goal_conditions, normal_text

_CHECKED = (re.compile(r"put \S+ in \S+"), re.compile(r"turn on \S+"))


def achieved_subgoals(triples: Iterable[Sequence[str]]) -> frozenset[str]:
    """What the triples show done, lower case: ``put x in y`` for every ``X In Y`` or ``X On Y`` (and
    ``put two x in y`` where its count suffix is 2 or more), ``turn on l`` for every ``L Is On``, ``x is
    s`` for every other ``X Is S`` (hot, cool, clean, sliced, open), ``holding x`` for ``Agent Holding X``,
    ``near x`` for an X in or on the receptacle the agent is at, ``at r`` for that receptacle."""
    triples = list(triples)
    at = {str(o).lower() for s, r, o in triples if str(s) == "Agent" and str(r) == "At"}
    done = set()
    for subject, relation, obj in triples:
        words = str(obj).split()
        names = [w for w in words if not is_count_suffix(w)]
        if len(names) != 1:
            continue
        count = max([int(w[1:]) for w in words if is_count_suffix(w)], default=1)
        s, r, o = str(subject).lower(), str(relation).lower(), names[0].lower()
        if r in ("in", "on"):
            done.add(f"put {s} in {o}")
            if o in at:
                done.add(f"near {s}")
            if count >= 2:
                done.add(f"put two {s} in {o}")
        elif r == "is":
            done.add(f"turn on {s}" if o == "on" else f"{s} is {o}")
        elif r == "holding" and s == "agent":
            done.add(f"holding {o}")
        elif r == "at" and s == "agent":
            done.add(f"at {o}")
    return frozenset(done)


def shows_done(subgoal: str, achieved: Collection[str]) -> bool:
    """False only for a checkable sub-goal (``put X in Y``, ``turn on L``) that ``achieved`` lacks."""
    text = normal_text(subgoal)
    if any(form.fullmatch(text) for form in _CHECKED):
        return text in achieved
    return True


def shows_goal(goal: str, achieved: Collection[str]) -> bool:
    """False only for a templated goal (``goal_conditions``) with a condition that ``achieved`` lacks."""
    needs = goal_conditions(goal)
    return needs is None or needs <= set(achieved)


def afford_end(afford: Collection[str] | None, rationales: Sequence[str],
               achieved: Collection[str] | None) -> list[str] | None:
    """``afford`` without ``End`` when the sub-goal or the goal rationale of ``rationales`` is not shown
    done in ``achieved``; unchanged when either is None (no restriction, no check) or the set has
    neither slot."""
    if afford is None or achieved is None:
        return None if afford is None else list(afford)
    if len(rationales) <= SUBGOAL:  # not a whole rationale set: neither slot is checked
        return list(afford)
    if shows_done(rationales[SUBGOAL], achieved) and shows_goal(rationales[GOAL], achieved):
        return list(afford)
    return [plan for plan in afford if plan.strip() != "End"]

