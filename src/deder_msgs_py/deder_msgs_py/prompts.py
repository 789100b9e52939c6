"""The prompt formats shared by training and the nodes: how a retrieved subgraph, the task and the
rationale set become model input text. Both sides import these, so what is trained is what runs."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

# The m = 7 RL-specific queries (paper §4.1), in the order they are answered. Each names one MDP feature.
QUERY_NAMES: tuple[str, ...] = (
    "goal",
    "state",
    "plan_history",
    "subgoal",
    "return_to_go",
    "target",
    "next_action_type",
)
QUERIES: tuple[str, ...] = (
    "What is the goal of the task?",
    "Which task-relevant objects and receptacles are known, and where are they?",
    "Which plans have been executed so far?",
    "What is the current sub-goal?",
    "What remains to be done to complete the task?",
    "Which object and receptacle should the next plan act on?",
    "What type of action should the next plan be?",
)
M_RATIONALES = len(QUERIES)
NEXT_ACTION_SLOT = QUERIES.index("What type of action should the next plan be?")

TRIPLE_SEP = "; "
RATIONALE_SEP = " | "
PLAN_MARKER = " => "


def format_triple(triple: Sequence[str]) -> str:
    """``("Apple", "On", "CounterTop")`` -> ``"Apple On CounterTop"``."""
    subject, relation, obj = triple
    return f"{subject} {relation} {obj}"


def format_subgraph(triples: Iterable[Sequence[str]]) -> str:
    """The retrieved subgraph g as text, triples in the given (deterministic) order."""
    return TRIPLE_SEP.join(format_triple(t) for t in triples)


def is_count_suffix(word: str) -> bool:
    """``x2``, ``x10``: the count a formatted triple of repeated instances ends with, not a name."""
    return word.startswith("x") and word[1:].isdigit()


def subgraph_entities(subgraph: str | Iterable[Sequence[str]]) -> set[str]:
    """The names a constrained plan may mention: subject and object of every retrieved triple (from the
    triples, or from their :func:`format_subgraph` text, where an ``xN`` count suffix is not a name)."""
    if isinstance(subgraph, str):
        triples = [t.split() for t in subgraph.split(TRIPLE_SEP.strip()) if t.split()]
        triples = [[w for w in t if not is_count_suffix(w)] for t in triples]
        return {w for t in triples if t for w in (t[0], t[-1])}
    return {name for t in subgraph for name in (t[0], t[-1])}


def reasoner_input(task: str, subgraph: str) -> str:
    """Encoder text of Φ_R for one step; the query identity comes from the soft prompt pools.

    The task as given; ``deder_task.grounding.reasoner_input`` follows it by the KG types its words name
    (``ReasonerConfig.ground_task``).
    """
    return f"task: {task.strip()} graph: {subgraph}"


def iterative_reasoner_input(task: str, subgraph: str, query: str, previous: Sequence[str]) -> str:
    """Encoder text for the ``Iterative`` variant: slot i sees the query and the earlier rationales."""
    before = RATIONALE_SEP.join(previous)
    return f"{reasoner_input(task, subgraph)} query: {query} previous: {before}"


def observation_inputs(task: str, observations: str) -> list[str]:
    """What an End2End Φ_P (``PlannerConfig.inputs == "observations"``) reads in place of a rationale set:
    the task and the step's KG-stage text (the raw history under ``KGConfig.reasoner_input="history"``)."""
    return [task, observations]


def planner_input(rationales: Sequence[str]) -> str:
    """Prompt of Φ_P: the rationale set, then the marker after which the plan string is generated."""
    return RATIONALE_SEP.join(r.strip() for r in rationales) + PLAN_MARKER
