"""DederPolicy: the Policy interface (reset / act) over U -> V -> Φ_R -> Φ_P, one plan per observation.

The three stages are module-level functions (``subgraph_stage``, ``reasoning_stage``,
``planning_stage``) so the ROS nodes call exactly the code the in-process policy runs, in this order.
The KG is supplied as a factory of per-episode subgraph functions ``(task, last_plan, observation) ->
subgraph``; :func:`deder_kg_factory` wires the embodied KG of ``deder_kg_node`` (U = update_graph,
V = retrieve_subgraph), any other callable (a fixed text in a test, say) works the same way. A function
may return a :class:`Retrieved` to name the whole KG's entities for constrained decoding; otherwise the
retrieved subgraph's own names are used.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field

from deder_msgs_py.prompts import format_subgraph, subgraph_entities
from deder_msgs_py.schemas import MAX_TEXT_CHARS
from deder_planner_node.modeling_planner import PlanningPolicy
from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

Triple = Sequence[str]


@dataclass(frozen=True)
class Retrieved:
    """V's subgraph of one step together with every entity of the whole KG it was retrieved from."""

    subgraph: str | list[Triple]
    entities: frozenset[str]
    avoid: frozenset[str] = frozenset()  # plans that just made no progress (EpisodeKG.futile)


SubgraphFn = Callable[[str, str | None, str], "str | list[Triple] | Retrieved"]
KgFactory = Callable[[], SubgraphFn]


def subgraph_stage(kg_fn: SubgraphFn, task: str, last_plan: str | None, observation: str) -> Retrieved:
    """U then V: the subgraph text Φ_R is prompted with, the entity names a constrained plan may use
    (the objects present in the whole KG when ``kg_fn`` reports them, else the subgraph's own) and the
    plans the no-progress guard avoids (none unless ``kg_fn`` reports them)."""
    retrieved = kg_fn(task, last_plan, observation)
    if not isinstance(retrieved, Retrieved):
        retrieved = Retrieved(retrieved, frozenset(subgraph_entities(retrieved)))
    sub = retrieved.subgraph
    return Retrieved(sub if isinstance(sub, str) else format_subgraph(sub), retrieved.entities, retrieved.avoid)


def reasoning_stage(reasoner: ReasoningPolicy, task: str, subgraph: str) -> list[str]:
    """Φ_R: the m rationales of this step."""
    return reasoner.generate(task, subgraph)


def planning_stage(planner: PlanningPolicy, rationales: Sequence[str], entities: set[str] | None,
                   avoid: Collection[str] = ()) -> str:  # fmt: skip
    """Φ_P: the plan string (grammar-constrained to ``entities`` when given; ``avoid``: the guard's)."""
    return planner.generate(list(rationales), entities, avoid)


def deder_kg_factory(config=None) -> KgFactory:
    """Per-episode subgraph functions over deder_kg_node's ``EpisodeKG`` (U = update_graph, V = retrieve):
    the same KG stage KgNode runs and the pipeline trained on."""
    from deder_kg_node.episode import EpisodeKG
    from deder_kg_node.graph import KGConfig

    cfg = config or KGConfig()

    def factory() -> SubgraphFn:
        kg = EpisodeKG(cfg)

        def subgraph(task: str, last_plan: str | None, observation: str) -> Retrieved:
            if kg.task != task:  # the first observation of an episode
                kg.reset(task)
            triples = kg.observe(observation, last_plan)
            return Retrieved(triples, frozenset(kg.entities()), frozenset(kg.futile))

        return subgraph

    return factory


def check_text(name: str, value: object) -> str:
    """``value`` when it is usable text: a TypeError for anything but ``str`` (None, bytes, ...), a
    ValueError past MAX_TEXT_CHARS, the limit the ROS nodes apply to the same payloads (a 1 MB task
    would otherwise cost seconds and hundreds of MB in every step)."""
    if not isinstance(value, str):
        raise TypeError(f"DederPolicy: the {name} must be str, got {type(value).__name__}"
                        + (" (decode bytes first)" if isinstance(value, (bytes, bytearray)) else ""))
    if len(value) > MAX_TEXT_CHARS:
        raise ValueError(f"DederPolicy: the {name} has {len(value)} characters, over the limit of {MAX_TEXT_CHARS}")
    return value


@dataclass
class StepRecord:
    """What one act() produced, with per-stage latencies in seconds (for /deder/plan_info and benches)."""

    subgraph: str = ""
    rationales: list[str] = field(default_factory=list)
    plan: str = ""
    latency: dict[str, float] = field(default_factory=dict)


class DederPolicy:
    """The distilled sLM policy: a plan string per observation from (task, observation) text only."""

    def __init__(
        self, reasoner: ReasoningPolicy, planner: PlanningPolicy, kg_factory: KgFactory, constrained: bool = False
    ) -> None:
        self.reasoner, self.planner, self.kg_factory, self.constrained = reasoner, planner, kg_factory, constrained
        self.task = ""
        self.last_plan: str | None = None
        self.last_step = StepRecord()
        self._kg_fn: SubgraphFn | None = None

    def reset(self, task_description: str) -> None:
        """Start an episode: a fresh KG, no previous plan (TypeError / ValueError: see check_text)."""
        self.task = check_text("task description", task_description)
        self.last_plan = None
        self._kg_fn = self.kg_factory()

    def act(self, observation: str) -> str:
        """U -> V -> Φ_R -> Φ_P for one observation; returns the plan string a_t."""
        if self._kg_fn is None:
            raise RuntimeError("DederPolicy.act() called before reset(task)")
        check_text("observation", observation)
        t0 = time.perf_counter()
        kg = subgraph_stage(self._kg_fn, self.task, self.last_plan, observation)
        subgraph = kg.subgraph
        t1 = time.perf_counter()
        rationales = reasoning_stage(self.reasoner, self.task, subgraph)
        t2 = time.perf_counter()
        plan = planning_stage(self.planner, rationales, set(kg.entities) if self.constrained else None, kg.avoid)
        t3 = time.perf_counter()
        self.last_step = StepRecord(subgraph, rationales, plan, {"kg": t1 - t0, "reasoner": t2 - t1, "planner": t3 - t2})
        self.last_plan = plan
        return plan
