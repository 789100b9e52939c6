"""End's affordance: whether the KG shows Φ_R's sub-goal rationale done. Plain logic, no rclpy.

Every task of the oracle's sub-goal vocabulary (``QUERIES``' sub-goal rationale) ends with one of two
forms: ``put X in Y`` (an X in or on a Y) and ``turn on L`` (the lamp L on). While Φ_R names one of these
as the current sub-goal and the step's retrieved triples do not show it (``X In Y`` / ``X On Y``,
``L Is On``, type names compared case-blind), ``End`` is not afforded: the agent would declare done on
what it has not seen. Any other sub-goal text (``heat apple``, a blanked slot, free text) leaves ``End``
as it was. Not in the paper: the simulator, like ALFWorld, wins an episode the moment its goal holds, so an
End written before that only ends the episode early; on a robot End is the agent's own "done".

Checked against the expert: every End in a procedural D_exp has its sub-goal shown in the step's
retrieved subgraph (``tests/test_subgoals.py``).
"""

from __future__ import annotations

import re
from collections.abc import Collection, Iterable, Sequence

from deder_msgs_py.prompts import QUERY_NAMES, is_count_suffix

SUBGOAL = QUERY_NAMES.index("subgoal")
_CHECKED = (re.compile(r"put \S+ in \S+"), re.compile(r"turn on \S+"))


def achieved_subgoals(triples: Iterable[Sequence[str]]) -> frozenset[str]:
    """The checkable sub-goals the triples show done, lower case: ``put x in y`` for every ``X In Y`` or
    ``X On Y``, ``turn on l`` for every ``L Is On`` (a count suffix ``x2`` on the object is dropped)."""
    done = set()
    for subject, relation, obj in triples:
        words = [w for w in str(obj).split() if not is_count_suffix(w)]
        if len(words) != 1:
            continue
        s, r, o = str(subject).lower(), str(relation).lower(), words[0].lower()
        if r in ("in", "on"):
            done.add(f"put {s} in {o}")
        elif r == "is" and o == "on":
            done.add(f"turn on {s}")
    return frozenset(done)


def shows_done(subgoal: str, achieved: Collection[str]) -> bool:
    """False only for a checkable sub-goal (``put X in Y``, ``turn on L``) that ``achieved`` lacks."""
    text = " ".join(str(subgoal).lower().split())
    if any(form.fullmatch(text) for form in _CHECKED):
        return text in achieved
    return True


def afford_end(afford: Collection[str] | None, rationales: Sequence[str],
               achieved: Collection[str] | None) -> list[str] | None:
    """``afford`` without ``End`` when the sub-goal rationale of ``rationales`` is not shown done in
    ``achieved``; unchanged when either is None (no restriction, no check) or the set has no sub-goal."""
    if afford is None or achieved is None or len(rationales) <= SUBGOAL:
        return None if afford is None else list(afford)
    if shows_done(rationales[SUBGOAL], achieved):
        return list(afford)
    return [plan for plan in afford if plan.strip() != "End"]
