"""How the teacher is asked: the transition text, the query prompt of eq. 1 (retrieved examples, the
transition, the earlier rationales, query q_l), the critic prompts of eq. 2, and answer clean-up."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from deder_msgs_py.prompts import M_RATIONALES, QUERIES, QUERY_NAMES

__all__ = [
    "CRITIC_PROMPTS",
    "M_RATIONALES",
    "QUERIES",
    "QUERY_NAMES",
    "clean_answer",
    "critic_messages",
    "parse_yes_no",
    "query_messages",
    "retrieval_text",
    "transition_text",
]

SYSTEM_PROMPT = (
    "You explain the decisions of a household robot. Answer the last question about the current step "
    "in a few words, in the style of the examples. Do not explain."
)
CRITIC_SYSTEM = "You check a robot's reasoning. Answer with yes or no."
# Several phrasings of q_cri (paper App. B); the majority of their votes is the verdict.
CRITIC_PROMPTS: tuple[str, ...] = (
    "Can the rationale {R} lead to the next plan {a}? Answer with yes or no.",
    "Rationale: {R}\nIs the plan {a} what this rationale says to do next? Answer with yes or no.",
    "Given the reasoning {R}, would a robot choose the plan {a} as its next step? Answer with yes or no.",
    "Does the reasoning {R} contain enough information to derive the plan {a}? Answer with yes or no.",
    "Reasoning: {R}\nPlan: {a}\nIs the plan consistent with the reasoning? Answer with yes or no.",
)
#: Characters of the observation shown to an LLM teacher; the room description can run past 1,000.
MAX_OBSERVATION_CHARS = 360
MAX_ANSWER_WORDS = 24
HISTORY_SHOWN = 4


def _history(row: Mapping[str, Any]) -> str:
    history = [str(p) for p in row.get("history") or []]
    return ", ".join(history[-HISTORY_SHOWN:]) or "none"


def _observation(row: Mapping[str, Any], limit: int = MAX_OBSERVATION_CHARS) -> str:
    text = " ".join(str(row.get("observation", "")).split())
    return text if len(text) <= limit else text[: limit - 3].rstrip() + "..."


def transition_text(row: Mapping[str, Any]) -> str:
    """τ = (o, a, h) as the LLM sees it: task, observation, recent plans and the expert's next plan."""
    return (
        f"Task: {str(row['task']).strip()}\n"
        f"Observation: {_observation(row)}\n"
        f"Plans so far: {_history(row)}\n"
        f"Next plan: {str(row['plan']).strip()}"
    )


def retrieval_text(row: Mapping[str, Any]) -> str:
    """The text E(·) embeds for F: task and plan first, so MiniLM's 128-token window keeps them."""
    return f"{str(row['task']).strip()} | {str(row['plan']).strip()} | {_observation(row)}"


def query_messages(
    examples: Sequence[Mapping[str, Any]], row: Mapping[str, Any], previous: Sequence[str], index: int
) -> tuple[dict[str, str], ...]:
    """Eq. 1's prompt for r_l: examples C_k as earlier chat turns answering q_l, then τ, {r_j}_{j<l}, q_l.

    Dialogue turns rather than one text block: the paper (App. C) notes chat LLMs need in-context examples
    designed as dialogue, and SmolLM2 copied example text verbatim from a block (docs/RESULTS.md).
    """
    if not 0 <= index < M_RATIONALES:
        raise ValueError(f"query index must be in [0, {M_RATIONALES}), got {index}")
    if len(previous) != index:
        raise ValueError(f"query {index} needs {index} earlier rationales, got {len(previous)}")
    messages = [{"role": "system", "content": SYSTEM_PROMPT}]
    for example in examples:
        messages.append({"role": "user", "content": f"{transition_text(example)}\nQuestion: {QUERIES[index]}"})
        messages.append({"role": "assistant", "content": str(example["rationales"][index])})
    earlier = "".join(f"\n{QUERIES[j]} {previous[j]}" for j in range(index))
    messages.append({"role": "user", "content": f"{transition_text(row)}{earlier}\nQuestion: {QUERIES[index]}"})
    return tuple(messages)


def critic_messages(rationales: Sequence[str], plan: str, phrasing: int) -> tuple[dict[str, str], ...]:
    """Eq. 2's q_cri in phrasing ``phrasing``: can the rationale set lead to the plan?"""
    joined = "; ".join(f"{QUERY_NAMES[i]}: {r}" for i, r in enumerate(rationales))
    prompt = CRITIC_PROMPTS[phrasing % len(CRITIC_PROMPTS)].format(R=f"[{joined}]", a=f"[{plan}]")
    return ({"role": "system", "content": CRITIC_SYSTEM}, {"role": "user", "content": prompt})


_PREFIX = re.compile(r"^\s*(?:A\d*|Answer|Rationale)\s*[:.)-]\s*", re.IGNORECASE)


def clean_answer(text: str) -> str:
    """First non-empty line, without an ``A3:``-style prefix, quotes or trailing dot, capped in words."""
    for line in str(text).splitlines():
        line = _PREFIX.sub("", line).strip().strip("\"'`*").strip()
        if line:
            words = line.split()[:MAX_ANSWER_WORDS]
            return " ".join(words).rstrip(".;,")
    return ""


_YES_NO = re.compile(r"\b(yes|no)\b", re.IGNORECASE)


def parse_yes_no(text: str) -> bool | None:
    """The first yes/no in a critic reply, or None when there is neither."""
    match = _YES_NO.search(str(text))
    return None if match is None else match.group(1).lower() == "yes"
