"""The main job's configuration: PipelineConfig nests one dataclass per concern, and each stage of
``deder pipeline`` is keyed by the sub-configs it reads (``deder_training.pipeline.build_stages``).

- ``data``: D_exp's task source and size (DataConfig);
- ``teacher``: who writes D_Rtn (``teachers.teacher_config.TeacherConfig``);
- ``rationales``: how D_Rtn is built from D_exp (``rationales.rationale_config.RationaleConfig``);
- ``kg``: the knowledge graph and its retriever (``deder_kg_node.graph.KGConfig``);
- ``train``: Φ_R and Φ_P's distillation (``learning.distill_config.DistillConfig``, with the pipeline's CPU budget;
  its ``seed`` and ``output_dir`` are set per training stage);
- ``dagger``: on-policy rationale aggregation rounds (AggregationConfig; our extension);
- ``eval``: the evaluation categories and how they are played (EvalConfig).

The command line (``deder_training.commands.pipeline_command``) is generated from these dataclasses.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

from deder_kg_node.graph import KGConfig
from deder_msgs_py.serving import DEFAULT_MAX_STEPS

from deder_training.data.categories import CATEGORIES, DEFAULT_SIZES
from deder_training.rationales.rationale_config import RationaleConfig
from deder_training.teachers.teacher_config import TeacherConfig

if TYPE_CHECKING:
    from deder_training.learning.distill_config import DistillConfig


def _at_least(owner: str, obj: Any, names: tuple[str, ...], low: int) -> None:
    for name in names:
        if int(getattr(obj, name)) < low:
            raise ValueError(f"{owner}.{name} must be >= {low}, got {getattr(obj, name)}")


@dataclass
class DataConfig:
    """D_exp: where its tasks come from and how many."""

    n_trajectories: int = 312
    """Expert trajectories in D_exp (the paper: 312); with ``tasks="alfred:DIR"``, ALFRED trials (each
    also played with ``human_per_task`` human descriptions)."""
    tasks: str = "procgen"
    """Task source of D_exp: procgen (the embedded default, no dataset) or alfred:DIR (real ALFRED trials
    in json_2.1.0 layout, with their human task descriptions; deder_training.data.task_sources)."""
    human_per_task: int = 1
    """alfred: episodes per trial with a human annotation as the task text, beside the templated one."""
    goal_reader: str = "finetune"
    """alfred: the learned goal reader trained on the same split's annotations and attached to every exported
    policy (finetune or heads: deder goals train --model; off: the word rules read human instructions);
    procgen ships the word rules"""

    def __post_init__(self) -> None:
        from deder_training.data.task_sources import parse_task_source

        _at_least("DataConfig", self, ("n_trajectories",), 1)
        _at_least("DataConfig", self, ("human_per_task",), 0)
        parse_task_source(self.tasks)
        if self.goal_reader not in ("finetune", "heads", "off"):
            raise ValueError(f"DataConfig.goal_reader must be finetune, heads or off, got {self.goal_reader!r}")

    @property
    def trains_reader(self) -> bool:
        """Whether the run trains and attaches a goal reader (ALFRED tasks, not off)."""
        return self.tasks != "procgen" and self.goal_reader != "off"

    def fingerprint(self, seed: int, max_steps: int) -> dict[str, Any]:
        """What D_exp depends on: the seed and the source (ALFRED trials also the step cap that decides
        which ones the expert solves, and the human descriptions per trial)."""
        data = {"seed": seed, **asdict(self)}
        data.pop("goal_reader")  # D_exp does not depend on it (the goal reader stage does)
        if self.tasks == "procgen":
            data.pop("human_per_task")
        else:
            data["max_steps"] = max_steps
        return data


@dataclass
class AggregationConfig:
    """On-policy rationale aggregation (deder_training.data.dagger; our extension, not in the paper): roll
    the student out, label its states with the expert and the teacher, continue training on D_Rtn plus
    every round's rows."""

    rounds: int = 0
    """Aggregation rounds after the first (Φ_R, Φ_P)."""
    beta: float = 0.5
    """Mixing schedule: round r executes the expert's plan with probability beta^r, else the student's."""
    fresh_tasks: int = 0
    """Fresh procedural tasks rolled out in each round beside D_exp's own tasks (new per round)."""
    reasoner_steps: int = 300
    """Φ_R optimizer steps of each round (continuing from the previous round's Φ_R)."""
    planner_steps: int = 500
    """Φ_P optimizer steps of each round (continuing from the previous round's Φ_P)."""

    #: What a round's training stages read (the rollouts do not).
    TRAINING = ("rounds", "reasoner_steps", "planner_steps")

    def __post_init__(self) -> None:
        _at_least("AggregationConfig", self, ("rounds", "fresh_tasks", "reasoner_steps", "planner_steps"), 0)
        if not 0.0 <= float(self.beta) <= 1.0:
            raise ValueError(f"AggregationConfig.beta must be in [0, 1], got {self.beta}")

    def fingerprint(self) -> dict[str, Any]:
        """What a round's rollouts depend on (its training stages are keyed by their DistillConfig)."""
        return {k: v for k, v in asdict(self).items() if k not in self.TRAINING}


@dataclass
class EvalConfig:
    """The four evaluation categories and how their episodes are played."""

    category_sizes: dict = field(default_factory=lambda: dict(DEFAULT_SIZES))
    """Tasks per evaluation category (the paper: 312 / 528 / 1415 / 58)."""
    limit: int = 50
    """Evaluate at most this many tasks per category, spread evenly (0: every task). Failing episodes run to
    the step limit, so the full 2,313 tasks cost far more than the CPU default's 30-minute budget."""
    constrained: str = "on"
    """Evaluate Φ_P's decoding constrained to the plan grammar and the KG's objects (on, the default:
    what the nodes serve), free (off), or both: eval/ holds the free-decoding results, eval/constrained/
    the constrained ones (with "on" alone, eval/constrained/ too)."""
    rounds: bool = False
    """Also evaluate every earlier aggregation round's policy (constrained decoding), under
    eval/rounds/round<r>/."""
    afford: bool = True
    """Constrained decoding writes only the plans the KG affords now (what is where, where the agent is,
    what it holds; not in the paper; docs/policies.md); false: any grammatical plan over the KG's objects."""
    workers: int = 1
    """Processes playing the evaluation's episodes (deder_training.evaluation.shards; the results of one
    process). Not part of the eval stage's fingerprint."""
    rules: str = "all"
    """The agent-side rules the policy is scored and served with: all, none (the paper's Φ_R -> Φ_P over
    the plan grammar) or NAME,... (deder_msgs_py.rule_registry; docs/rules.md); also the aggregation
    rounds' rollouts. afford: false turns the affordance off as well."""
    executor: str = "agent"
    """How the simulator grounds type-level plans: agent (from what the agent observed and the goal it
    holds, as a robot's skill layer can) or oracle (the environment's goal and placement; for comparison).
    Also the aggregation rounds' rollouts."""

    def __post_init__(self) -> None:
        from deder_msgs_py.rule_registry import parse_rules
        from deder_msgs_py.serving import EXECUTORS

        if self.executor not in EXECUTORS:
            raise ValueError(f"EvalConfig.executor: expected one of {list(EXECUTORS)}, got {self.executor!r}")
        parse_rules(self.rules)  # ValueError naming the known rules
        _at_least("EvalConfig", self, ("workers",), 1)
        _at_least("EvalConfig", self, ("limit",), 0)
        unknown = set(self.category_sizes) - set(CATEGORIES)
        if unknown:
            raise ValueError(f"EvalConfig.category_sizes: unknown categories {sorted(unknown)}")
        small = {k: v for k, v in self.category_sizes.items() if int(v) < 1}
        if small:
            raise ValueError(f"EvalConfig.category_sizes must be >= 1, got {small}")
        if self.constrained not in ("both", "on", "off"):
            raise ValueError(f"EvalConfig.constrained must be both|on|off, got {self.constrained!r}")

    def fingerprint(self) -> dict[str, Any]:
        """What the eval stage's results depend on (the categories stage is keyed by the sizes; the
        number of processes changes no result)."""
        return {k: v for k, v in asdict(self).items() if k not in ("category_sizes", "workers")}


def default_train() -> DistillConfig:
    """The pipeline's CPU budget of Φ_R and Φ_P (DistillConfig's own defaults are a library's)."""
    from deder_reasoner_node.configuration_reasoner import ReasonerConfig

    from deder_training.learning.distill_config import DistillConfig

    # P = 8, not the paper's 20: a Φ_R step is much cheaper at the tiny size (docs/RESULTS.md). Φ_P's 1,500
    # steps of batch 32: fewer, smaller steps left Φ_P copying the wrong object out of right rationales.
    return DistillConfig(reasoner_steps=700, copy_pretrain_steps=300, planner_steps=1500, lr_schedule="cosine",
                         reasoner=ReasonerConfig(prompt_length=8))


@dataclass
class PipelineConfig:
    """Everything the main job needs; the defaults are the embedded default (CPU, no dataset)."""

    out: str = "runs/default"
    """Output root: one folder per stage."""
    seed: int = 0
    """Seed of data generation (D_exp, the categories, the aggregation rounds' tasks)."""
    train_seeds: tuple[int, ...] = (0,)
    """Seeds of independently trained (Φ_R, Φ_P) pairs; SR and GC are mean ± std over them (the paper
    trains 3: ``--train-seeds 0 1 2``; the CPU default trains one to stay within 30 minutes)."""
    max_steps: int = DEFAULT_MAX_STEPS
    """Step limit per episode (ALFWorld's cap): evaluation, aggregation rollouts, ALFRED trials' expert."""
    threads: int | str = "auto"
    """torch CPU threads, or ``auto``: the cores free when the job starts (deder_training.learning.threads; more
    threads than free cores slows small models down 5-20x)."""
    data: DataConfig = field(default_factory=DataConfig)
    teacher: TeacherConfig = field(default_factory=TeacherConfig)
    rationales: RationaleConfig = field(default_factory=RationaleConfig)
    kg: KGConfig = field(default_factory=KGConfig)
    train: DistillConfig = field(default_factory=default_train)
    dagger: AggregationConfig = field(default_factory=AggregationConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    #: The nested sub-configs, by field name.
    SECTIONS = ("data", "teacher", "rationales", "kg", "train", "dagger", "eval")

    def __post_init__(self) -> None:
        from deder_training.learning.threads import resolve_threads

        resolve_threads(self.threads)
        _at_least("PipelineConfig", self, ("max_steps",), 1)
        if not self.train_seeds or len(set(self.train_seeds)) != len(self.train_seeds):
            raise ValueError(f"PipelineConfig.train_seeds must name distinct seeds, got {self.train_seeds}")
        if self.teacher.kind == "openai":  # a missing model or URL is found now, not after D_exp is built
            self.teacher.resolved_model(), self.teacher.resolved_base_url()

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form (``pipeline_config.json``); the teacher's key is never written."""
        data = asdict(self)
        data["teacher"].pop("api_key")
        data["rationales"] = self.rationales.as_dict()
        return data

    def serving(self, train_seed: int | None = None):
        """The serving contract this run scores its policies with, and exports beside each (the one
        source of both: deder_msgs_py.serving): the eval section's decoding, the trained Φ_P's guard and
        beams, the step cap, and where the policy came from."""
        from deder_msgs_py.serving import Serving

        planner = self.train.planner
        seeds = {"data": self.seed, "train": train_seed, "eval": [train_seed]} if train_seed is not None else {}
        from deder_msgs_py.rule_registry import parse_rules

        rules = parse_rules(self.eval.rules)
        reader = {"goal_reader": "goal_reader"} if self.data.trains_reader else {}  # pipeline.attach_reader
        return Serving(constrained=self.eval.constrained != "off", num_beams=planner.num_beams,
                       max_steps=self.max_steps, executor=self.eval.executor, seeds=seeds, **reader,
                       **{**rules, "afford": rules["afford"] and self.eval.afford,
                          "guard": rules["guard"] and planner.avoid_futile_repeat})

    def rationales_fingerprint(self) -> dict[str, Any]:
        """What D_Rtn depends on: the teacher, and the construction settings changed from their defaults
        (the default construction keeps the fingerprint it had before they were part of it)."""
        changed = self.rationales.changed()
        return {**self.teacher.fingerprint(), **({"rationales": changed} if changed else {})}
