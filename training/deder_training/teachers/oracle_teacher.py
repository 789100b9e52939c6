"""The oracle teacher: a deterministic annotator, not an LLM. It answers each RL-specific query from the
``oracle`` dict of a D_exp row (simulator ground truth restricted to what the agent has observed) in
short phrases a tiny student can learn to produce from the knowledge graph. Facts about the scene are
written the way the KG writes its triples (``Apple On CounterTop``, ``Agent At CounterTop``): the student
then copies tokens it reads in its input instead of learning a second spelling of every object type."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from deder_msgs_py.prompts import QUERY_NAMES

from deder_training.teachers.base import Teacher, TeacherError, TeacherReply, TeacherRequest

ORACLE_DESCRIPTION = "oracle: deterministic annotator from simulator ground truth (not an LLM)"
#: How many past plans the plan-history rationale names (older ones rarely matter for the next plan).
HISTORY_WINDOW = 3
#: How many task-relevant facts the state rationale lists.
STATE_FACTS = 4


def _low(text: Any) -> str:
    return str(text or "").strip().lower()


def answer_goal(row: Mapping[str, Any]) -> str:
    """``put a clean apple in fridge``."""
    return _low(row["oracle"].get("goal_text")) or _low(row.get("task"))


def _kg(text: Any) -> str:
    """An object type or relation as the KG spells it (``CounterTop``, ``On``)."""
    return str(text or "").strip()


def answer_state(row: Mapping[str, Any]) -> str:
    """``Apple On CounterTop; Agent At CounterTop; holding nothing`` (KG triples, KG spelling)."""
    oracle = row["oracle"]
    facts = [f"{_kg(o)} {_kg(r).capitalize()} {_kg(p)}" for o, r, p in list(oracle.get("relevant") or [])[:STATE_FACTS]]
    location = _kg(oracle.get("location"))
    facts.append(f"Agent At {location}" if location else "agent in middle of room")
    holding = _kg(oracle.get("holding"))
    facts.append(f"Agent Holding {holding}" if holding else "holding nothing")
    return "; ".join(facts)


def answer_plan_history(row: Mapping[str, Any]) -> str:
    """``GotoLocation CounterTop, PickupObject Apple CounterTop`` (the last few plans), ``none`` at t=0."""
    history = [str(p) for p in row.get("history") or []]
    return ", ".join(history[-HISTORY_WINDOW:]) or "none"


def answer_subgoal(row: Mapping[str, Any]) -> str:
    """``pick up apple``; ``task complete`` once nothing is left."""
    return _low(row["oracle"].get("subgoal")) or "task complete"


def answer_return_to_go(row: Mapping[str, Any]) -> str:
    """``clean apple, put apple in fridge`` (sub-goals after the current one), ``none`` when last."""
    remaining = [_low(s) for s in row["oracle"].get("remaining") or [] if _low(s)]
    return ", ".join(remaining) or "none"


def answer_target(row: Mapping[str, Any]) -> str:
    """``Apple CounterTop``: the object and receptacle the next plan acts on (KG spelling)."""
    oracle = row["oracle"]
    parts = [_kg(oracle.get("target_object")), _kg(oracle.get("target_receptacle"))]
    return " ".join(p for p in parts if p) or "none"


def answer_next_action_type(row: Mapping[str, Any]) -> str:
    """``PickupObject``."""
    return str(row["oracle"].get("action_type") or "").strip() or str(row.get("plan", "End")).split()[0]


ANSWERS: dict[str, Callable[[Mapping[str, Any]], str]] = {
    "goal": answer_goal,
    "state": answer_state,
    "plan_history": answer_plan_history,
    "subgoal": answer_subgoal,
    "return_to_go": answer_return_to_go,
    "target": answer_target,
    "next_action_type": answer_next_action_type,
}
if tuple(ANSWERS) != QUERY_NAMES:  # the students are trained on rationales in QUERIES order
    raise ImportError(f"oracle answers {tuple(ANSWERS)} do not match QUERY_NAMES {QUERY_NAMES}")


def oracle_rationales(row: Mapping[str, Any]) -> list[str]:
    """All m rationales for one D_exp row, in ``QUERY_NAMES`` order."""
    return [ANSWERS[name](row) for name in QUERY_NAMES]


class OracleTeacher(Teacher):
    """Answers ``query:<name>`` requests from the row's ``oracle`` dict; refuses critic requests."""

    kind = "oracle"
    deterministic = True  # retrying with other examples cannot change a ground-truth answer

    @property
    def identity(self) -> dict[str, Any]:
        return {"kind": self.kind, "description": ORACLE_DESCRIPTION, "history_window": HISTORY_WINDOW}

    def cache_material(self, request: TeacherRequest) -> dict[str, Any]:
        # The oracle's answer depends on the ground truth, which the LLM prompt deliberately omits.
        row = request.context.get("row") or {}
        return {"purpose": request.purpose, "oracle": row.get("oracle"), "history": row.get("history"),
                "task": row.get("task"), "plan": row.get("plan")}

    def complete(self, request: TeacherRequest) -> TeacherReply:
        kind, _, name = request.purpose.partition(":")
        if kind != "query" or name not in ANSWERS:
            raise TeacherError(
                f"oracle teacher answers only 'query:<name>' requests, got {request.purpose!r} "
                "(use the rule critic, or configure an LLM critic)"
            )
        row = request.context.get("row")
        if not isinstance(row, Mapping) or not isinstance(row.get("oracle"), Mapping):
            raise TeacherError("oracle teacher needs the D_exp row with its 'oracle' dict in request.context")
        try:
            return TeacherReply(text=ANSWERS[name](row))
        except (KeyError, TypeError, ValueError) as err:
            raise TeacherError(f"oracle dict unusable for {name}: {err!r}") from err

    def describe(self) -> str:
        return ORACLE_DESCRIPTION
