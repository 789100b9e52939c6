"""DederPolicy: the Policy interface (reset / act) over U -> V -> Φ_R -> Φ_P, one plan per observation.

The three stages are module-level functions (``subgraph_stage``, ``reasoning_stage``,
``planning_stage``), run in this order by ``act_batch``, the one in-process step (``DederPolicy.act`` is a
batch of one; the evaluation harness steps many episodes with it). The ROS nodes run the same pieces
across processes: kg_node the same ``EpisodeKG`` (U then V), reasoner_node ``ReasoningPolicy.generate``
and planner_node ``PlanningPolicy.generate`` with the same entities and avoided plans.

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

from deder_msgs_py.prompts import format_subgraph, observation_inputs, subgraph_entities
from deder_msgs_py.rule_registry import GOAL_RULES
from deder_msgs_py.schemas import MAX_TEXT_CHARS
from deder_planner_node.modeling_planner import PlanningPolicy
from deder_reasoner_node.modeling_reasoner import ReasoningPolicy
from deder_task.end_checks import achieved_subgoals
from deder_task.goal_affordance import goal_afford
from deder_task.goal_grounding import instruction_goal

Triple = Sequence[str]


@dataclass(frozen=True)
class Retrieved:
    """V's subgraph of one step together with every entity of the whole KG it was retrieved from."""

    subgraph: str | list[Triple]
    entities: frozenset[str]
    avoid: frozenset[str] = frozenset()  # plans that just made no progress (EpisodeKG.futile)
    afford: frozenset[str] | None = None  # the plans the KG affords now (EpisodeKG.affordable_plans); None: any
    achieved: frozenset[str] | None = None  # sub-goals the subgraph shows done (end_checks.achieved_subgoals); None: no End check
    task: str = ""  # the task the KG goes on under (EpisodeKG.task: a lamp or receptacle grounded on the room); "": the policy's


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
    return Retrieved(sub if isinstance(sub, str) else format_subgraph(sub), retrieved.entities, retrieved.avoid,
                     retrieved.afford, retrieved.achieved, retrieved.task)


def reasoning_stage(reasoner: ReasoningPolicy, tasks: Sequence[str], subgraphs: Sequence[str]) -> list[list[str]]:
    """Φ_R: the m rationales of each step of a batch (one batched decode)."""
    return reasoner.generate_batch(list(tasks), list(subgraphs))


def planning_stage(planner: PlanningPolicy, rationales: Sequence[str], entities: set[str] | None,
                   avoid: Collection[str] = (), afford: Collection[str] | None = None,
                   achieved: Collection[str] | None = None, task: str | None = None,
                   goal_rules: Collection[str] = GOAL_RULES) -> str:  # fmt: skip
    """Φ_P: the plan string (grammar-constrained to ``entities`` when given, and then to the plans in
    ``afford`` when given that fit the goal: ``task`` when it is a goal template, else Φ_R's goal
    rationale; no ``End`` before ``achieved`` shows it done, ``deder_task.goal_affordance.goal_afford``
    with the ``goal_rules`` that are on; ``avoid``: the guard's)."""
    return planner.generate(list(rationales), entities, avoid,
                            afford=goal_afford(afford, rationales, achieved, task, goal_rules))


def deder_kg_factory(config=None, search_memory: bool = True, seen_goal: bool = True) -> KgFactory:
    """Per-episode subgraph functions over deder_kg_node's ``EpisodeKG`` (U = update_graph, V = retrieve):
    the same KG stage KgNode runs and the pipeline trained on (``search_memory``, ``seen_goal``: as
    EpisodeKG's)."""
    from deder_kg_node.episode import EpisodeKG
    from deder_kg_node.graph import KGConfig

    cfg = config or KGConfig()

    def factory() -> SubgraphFn:
        kg = EpisodeKG(cfg, search_memory, seen_goal)
        started = False

        def subgraph(task: str, last_plan: str | None, observation: str) -> Retrieved:
            nonlocal started
            if not started:  # the first observation of an episode
                kg.reset(task)
                started = True
            elif kg.task != task:  # the policy read the instruction as a goal (DederPolicy.translate_goal)
                kg.retask(task)
            triples = kg.observe(observation, last_plan)
            # The "− KG" ablation: Φ_R reads the raw history (EpisodeKG.observe_text), End is checked on V's triples.
            text = kg.history_text() if cfg.reasoner_input == "history" else triples
            entities = kg.entities()
            return Retrieved(text, frozenset(entities), frozenset(kg.futile), frozenset(kg.affordable_plans(entities)),
                             achieved_subgoals(triples), kg.task)

        subgraph.episode_kg = kg  # DederPolicy.reset hands it the learned goal reading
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
        self, reasoner: ReasoningPolicy, planner: PlanningPolicy, kg_factory: KgFactory, constrained: bool = False,
        view: Callable[[Sequence[str]], list[str]] | None = None, afford: bool = True, translate_goal: bool = True,
        goal_rules: Collection[str] = GOAL_RULES, goal_reader=None,
    ) -> None:
        self.reasoner, self.planner, self.kg_factory, self.constrained = reasoner, planner, kg_factory, constrained
        self.view = view  # what Φ_P is shown of the rationale set (rationale_views.RationaleView; None: all)
        # Constrained decoding writes only the plans the KG affords (Retrieved.afford); False: any
        # grammatical plan over the KG's objects, the decoding of before session 15.
        self.afford = afford
        # A human instruction is read as the templated goal Φ_R's first goal rationale grounds to
        # (goal_grounding.instruction_goal), and the episode goes on with that goal as its task (not in the paper;
        # kg_node's translate_goal, StepServer.first_plan, does the same). False: the instruction throughout.
        self.translate_goal = translate_goal
        self.goal_rules = frozenset(goal_rules)  # the goal rules goal_afford applies (rule_registry.GOAL_RULES)
        # The learned goal reader (deder_kg_node.goal_reader.GoalReader; None: the word rules): with
        # translate_goal, a human instruction is read by it at reset, before step 0, and its doubtful slots
        # are settled on the room as the KG shows it (EpisodeKG.goal_reading), as kg_node does.
        self.goal_reader = goal_reader
        self.goal_reading = None
        self.task = ""
        self._first_step = True
        self.last_plan: str | None = None
        self.last_step = StepRecord()
        self.last_entities: set[str] | None = None  # what the last plan was decoded over (None: free decoding)
        self._kg_fn: SubgraphFn | None = None

    @property
    def held_goal(self) -> str:
        """The goal the policy goes on with (the task, or the goal template it read a human instruction as):
        what the agent executor grounds plans with, as kg_node's ``KnowledgeGraph.task`` tells a robot."""
        return self.task

    def reset(self, task_description: str) -> None:
        """Start an episode: a fresh KG, no previous plan (TypeError / ValueError: see check_text)."""
        self.task = check_text("task description", task_description)
        self.last_plan = None
        self._first_step = True
        self._kg_fn = self.kg_factory()
        reader = self.goal_reader if self.translate_goal else None
        self.goal_reading = reader.episode(self.task) if reader is not None else None
        if self.goal_reading is not None:
            self.task = self.goal_reading.goal
            self._kg_fn.episode_kg.goal_reading = self.goal_reading

    def act(self, observation: str) -> str:
        """U -> V -> Φ_R -> Φ_P for one observation; returns the plan string a_t (a batch of one)."""
        return act_batch([self], [observation])[0]


def act_batch(policies: Sequence[DederPolicy], observations: Sequence[str]) -> list[str]:
    """One step of many episodes: U and V per episode, one batched Φ_R decode per distinct reasoner, Φ_P
    per episode; each plan is the one ``policy.act(observation)`` alone gives (each episode sees only its
    own task and observations). Latencies are the batch's, shared out over its episodes."""
    groups: dict[int, list[int]] = {}
    for i, p in enumerate(policies):
        groups.setdefault((id(p.reasoner), p.planner.config.inputs), []).append(i)
    plans: list[str] = [""] * len(policies)
    for members in groups.values():
        done = _step_sharing_a_reasoner([policies[i] for i in members], [observations[i] for i in members])
        for i, plan in zip(members, done, strict=True):
            plans[i] = plan
    return plans


def _step_sharing_a_reasoner(policies: Sequence[DederPolicy], observations: Sequence[str]) -> list[str]:
    for p in policies:
        if p._kg_fn is None:
            raise RuntimeError("DederPolicy.act() called before reset(task)")
    for o in observations:
        check_text("observation", o)
    t0 = time.perf_counter()
    stages = [subgraph_stage(p._kg_fn, p.task, p.last_plan, o) for p, o in zip(policies, observations, strict=True)]
    for p, kg in zip(policies, stages, strict=True):
        p.task = kg.task or p.task  # the KG may have grounded the goal's lamp or receptacle on the room (EpisodeKG.observe)
    t1 = time.perf_counter()
    if policies[0].planner.config.inputs == "observations":  # End2End: Φ_P reads the task and g, no Φ_R
        rationale_sets = [observation_inputs(p.task, kg.subgraph) for p, kg in zip(policies, stages, strict=True)]
    else:
        rationale_sets = reasoning_stage(policies[0].reasoner, [p.task for p in policies], [kg.subgraph for kg in stages])
    t2 = time.perf_counter()
    plans = []
    for p, kg, rationales in zip(policies, stages, rationale_sets, strict=True):
        if p.view is not None:
            rationales = p.view(rationales)
        p.last_entities = set(kg.entities) if p.constrained else None
        plan = planning_stage(p.planner, rationales, p.last_entities, kg.avoid,
                              kg.afford if p.constrained and p.afford else None, kg.achieved, p.task, p.goal_rules)
        p.last_plan = plan
        p.last_step = StepRecord(kg.subgraph, rationales, plan, {})
        if p._first_step and p.translate_goal:
            p.task = instruction_goal(p.task, rationales) or p.task  # the KG goes on under it (EpisodeKG.retask)
        p._first_step = False
        plans.append(plan)
    t3 = time.perf_counter()
    share = {"kg": t1 - t0, "reasoner": t2 - t1, "planner": t3 - t2}
    for p in policies:
        p.last_step.latency = {k: v / len(policies) for k, v in share.items()}
    return plans
