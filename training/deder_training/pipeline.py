"""The main job, ``deder pipeline``: D_exp -> D_Rtn -> Φ_R -> Φ_P -> evaluation on the four categories.

Each stage is resumable (``deder_training.stages``): a rerun skips finished stages whose config and inputs
are unchanged, and the training stages resume from their last checkpoint.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import KGConfig
from tqdm.auto import tqdm

from deder_training.evaluation.policy_dir import export_policy, policy_parts
from deder_training.stages import Stage, run_stage


@dataclass
class PipelineConfig:
    """Everything the main job needs; the defaults are the embedded default (CPU, no dataset)."""

    out: str = "runs/default"
    """Output root: one folder per stage."""
    seed: int = 0
    """Seed of data generation and of training."""
    n_trajectories: int = 312
    """Expert trajectories in D_exp (the paper: 312); with ``tasks="alfred:DIR"``, ALFRED trials (each
    also played with ``human_per_task`` human descriptions)."""
    tasks: str = "procgen"
    """Task source of D_exp: procgen (the embedded default, no dataset) or alfred:DIR (real ALFRED trials
    in json_2.1.0 layout, with their human task descriptions; deder_training.data.task_sources)."""
    human_per_task: int = 1
    """alfred: episodes per trial with a human annotation as the task text, beside the templated one."""
    category_sizes: dict = field(default_factory=lambda: {
        "train": 312, "seen": 528, "unseen_spatial": 1415, "unseen_environment": 58})
    """Tasks per evaluation category (the paper: 312 / 528 / 1415 / 58)."""
    train_seeds: tuple[int, ...] = (0,)
    """Seeds of independently trained (Φ_R, Φ_P) pairs; SR and GC are mean ± std over them (the paper
    trains 3: ``--train-seeds 0 1 2``; the CPU default trains one to stay within 30 minutes)."""
    max_steps: int = 50
    """Step limit per evaluation episode (ALFWorld's cap)."""
    eval_limit: int = 50
    """Evaluate at most this many tasks per category, spread evenly (0: every task). Failing episodes run to
    the step limit, so the full 2,313 tasks cost far more than the CPU default's 30-minute budget."""
    teacher: str = "oracle"
    """Teacher of the rationale dataset: oracle (simulator ground truth), local (SmolLM2) or openai."""
    teacher_model: str = ""
    """openai teacher: the served model name ("" = $DEDER_TEACHER_MODEL or $OPENAI_MODEL); local: a model
    directory or .gguf file ("" = the SmolLM2 GGUF)."""
    teacher_base_url: str = ""
    """openai teacher: the endpoint root ("" = $DEDER_TEACHER_BASE_URL or $OPENAI_BASE_URL). The key is
    read from $DEDER_TEACHER_API_KEY or $OPENAI_API_KEY only, so it is never written to a run folder."""
    teacher_concurrency: int = 4
    """openai teacher: requests in flight (a wave of this many transitions is annotated at once)."""
    size: str = "tiny"
    """Model size preset: tiny (CPU default) or paper (t5-small + gpt2 shapes)."""
    reasoner_steps: int = 700
    """Optimizer steps of the Φ_R loop."""
    copy_pretrain_steps: int = 300
    """Copy-pretraining steps of a from-scratch T5 before the Φ_R loop (deder_training.learning.pretrain; stands
    in for the pretrained t5-small weights of the paper; skipped when such weights are loaded)."""
    planner_steps: int = 1500
    """Optimizer steps of the Φ_P loop (batch 32; fewer, smaller steps left Φ_P copying the wrong object
    out of right rationales: docs/RESULTS.md)."""
    kg: dict = field(default_factory=lambda: {"encoder": "minilm"})
    """KGConfig fields (δ, top_k, encoder, ...)."""
    prompt_length: int = 8
    """Length of each soft prompt θ_Pre/θ_Pos/θ_Dec. The paper uses 20; the tiny CPU default uses 8,
    which makes a Φ_R training step much cheaper (docs/RESULTS.md)."""
    batch_size: int = 8
    """Φ_R anchors per optimizer step (Φ_P takes DistillConfig.planner_batch_size rows)."""
    lr: float = 1e-3
    """Peak learning rate of both loops."""
    ground_task: bool = False
    """Follow the task in Φ_R's input by the KG types its words name (ReasonerConfig.ground_task,
    deder_msgs_py.grounding; not in the paper)."""
    rationale_weights: dict = field(default_factory=dict)
    """Weights of single rationales in L_Rtn by query name (``{"state": 0.3}``; unnamed ones weigh 1; empty:
    the paper's unweighted sum). Not in the paper."""
    lr_schedule: str = "cosine"
    """constant or cosine, after a linear warm-up over 5% of the steps (DistillConfig.lr_schedule)."""
    constrained: str = "on"
    """Evaluate Φ_P's decoding constrained to the plan grammar and the KG's objects (on, the default:
    what the nodes serve), free (off), or both: eval/ holds the free-decoding results, eval/constrained/
    the constrained ones (with "on" alone, eval/constrained/ too)."""
    threads: int | str = "auto"
    """torch CPU threads, or ``auto``: the cores free when the job starts (deder_training.learning.threads; more
    threads than free cores slows small models down 5-20x)."""
    checkpoint_every: int = 100
    """Training checkpoints every this many optimizer steps (and at the end of each loop): what an
    interrupted run loses at most. Not part of any stage's fingerprint (it changes no result)."""
    device: str = "cpu"
    """torch device of the training loops (cuda when a GPU is at hand); evaluation runs on the CPU."""
    dagger_rounds: int = 0
    """On-policy rationale aggregation rounds after the first (Φ_R, Φ_P) (deder_training.data.dagger; our
    extension, not in the paper): roll the student out, label its states with the expert and the
    teacher, continue training on D_Rtn plus every round's rows."""
    dagger_beta: float = 0.5
    """Mixing schedule: round r executes the expert's plan with probability beta^r, else the student's."""
    dagger_fresh_tasks: int = 0
    """Fresh procedural tasks rolled out in each round beside D_exp's own tasks (new per round)."""
    dagger_reasoner_steps: int = 300
    """Φ_R optimizer steps of each round (continuing from the previous round's Φ_R)."""
    dagger_planner_steps: int = 500
    """Φ_P optimizer steps of each round (continuing from the previous round's Φ_P)."""
    eval_rounds: bool = False
    """Also evaluate every earlier round's policy (constrained decoding), under eval/rounds/round<r>/."""
    eval_workers: int = 1
    """Processes playing the evaluation's episodes (deder_training.evaluation.shards; the results of one
    process). Not part of the eval stage's fingerprint."""
    grad_accum: int = 1
    """Gradient accumulation: parts each training worker cuts its share of a batch into (same update, less
    memory per pass; deder_training.learning.workers). Not part of any fingerprint (it changes no result)."""
    mixed_precision: str = "no"
    """Autocast of the training loops: no, bf16, or fp16 (CUDA only)."""

    def __post_init__(self) -> None:
        if self.n_trajectories < 1:
            raise ValueError(f"PipelineConfig.n_trajectories must be >= 1, got {self.n_trajectories}")
        from deder_training.data.task_sources import parse_task_source

        parse_task_source(self.tasks)
        from deder_training.learning.threads import resolve_threads

        resolve_threads(self.threads)
        for name in ("max_steps", "batch_size", "prompt_length", "checkpoint_every", "teacher_concurrency",
                     "grad_accum", "eval_workers"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"PipelineConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("eval_limit", "reasoner_steps", "planner_steps", "copy_pretrain_steps"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"PipelineConfig.{name} must be >= 0, got {getattr(self, name)}")
        small = {k: v for k, v in self.category_sizes.items() if int(v) < 1}
        if small:
            raise ValueError(f"PipelineConfig.category_sizes must be >= 1, got {small}")
        from deder_msgs_py.prompts import QUERY_NAMES

        unknown_slots = sorted(set(self.rationale_weights) - set(QUERY_NAMES))
        if unknown_slots:
            raise ValueError(f"PipelineConfig.rationale_weights: unknown rationales {unknown_slots}; "
                             f"known: {list(QUERY_NAMES)}")
        if any(not isinstance(w, (int, float)) or w < 0 for w in self.rationale_weights.values()):
            raise ValueError(f"PipelineConfig.rationale_weights must be numbers >= 0, got {self.rationale_weights}")
        if not float(self.lr) > 0:
            raise ValueError(f"PipelineConfig.lr must be > 0, got {self.lr}")
        if self.human_per_task < 0:
            raise ValueError(f"PipelineConfig.human_per_task must be >= 0, got {self.human_per_task}")
        unknown = set(self.category_sizes) - {"train", "seen", "unseen_spatial", "unseen_environment"}
        if unknown:
            raise ValueError(f"PipelineConfig.category_sizes: unknown categories {sorted(unknown)}")
        if self.constrained not in ("both", "on", "off"):
            raise ValueError(f"PipelineConfig.constrained must be both|on|off, got {self.constrained!r}")
        if not self.train_seeds or len(set(self.train_seeds)) != len(self.train_seeds):
            raise ValueError(f"PipelineConfig.train_seeds must name distinct seeds, got {self.train_seeds}")
        KGConfig(**self.kg)  # validates the KG fields early
        if self.teacher == "openai":  # a missing model or URL is found now, not after D_exp is built
            from deder_training.teachers.config import TeacherConfig

            resolved = TeacherConfig.from_dict(teacher_config(self))
            resolved.resolved_model(), resolved.resolved_base_url()
        from deder_training.learning.distill import resolve_device

        resolve_device(self.device)
        from deder_training.learning.workers import check_precision

        check_precision(self.mixed_precision, self.device)
        for name in ("dagger_rounds", "dagger_fresh_tasks", "dagger_reasoner_steps", "dagger_planner_steps"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"PipelineConfig.{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= float(self.dagger_beta) <= 1.0:
            raise ValueError(f"PipelineConfig.dagger_beta must be in [0, 1], got {self.dagger_beta}")


#: Named budgets of ``deder pipeline --preset``: PipelineConfig fields a preset sets (flags given on the
#: command line still win). ``long``: the default, then one on-policy aggregation round over D_exp's
#: tasks and as many fresh ones, every round evaluated (about 75 minutes on the 2-core CPU; docs/RESULTS.md).
PRESETS: dict[str, dict] = {
    "default": {},
    "long": {"dagger_rounds": 1, "dagger_fresh_tasks": 312, "eval_rounds": True},
}


def read_jsonl(path: Path) -> list[dict]:
    """All rows of a JSONL file."""
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def attach_subgraphs(expert_rows: Iterable[dict], kg_config: KGConfig, progress: bool = True) -> dict[tuple, str]:
    """Replay every D_exp episode through the KG stage; (episode, step) -> the subgraph text Φ_R sees.

    The replay runs over the full expert episodes (not only accepted D_Rtn rows) because g_t depends on
    every earlier observation and action of the episode.
    """
    episodes: dict[int, list[dict]] = defaultdict(list)
    for row in expert_rows:
        episodes[row["episode"]].append(row)
    subgraphs: dict[tuple, str] = {}
    kg = EpisodeKG(kg_config)
    for episode, rows in tqdm(sorted(episodes.items()), desc="knowledge graphs", disable=not progress):
        rows.sort(key=lambda r: r["step"])
        kg.reset(rows[0]["task"])
        for row in rows:
            subgraphs[(episode, row["step"])] = kg.observe_text(row["observation"], row["prev_plan"] or None)
    return subgraphs


@dataclass(frozen=True)
class RunPaths:
    """Where a run's stages write, under its output root."""

    root: Path

    def stage(self, name: str) -> Path:
        """The folder of a data stage: expert, categories, rationales, kg or eval."""
        return self.root / name

    @property
    def expert_jsonl(self) -> Path:
        return self.root / "expert" / "expert.jsonl"

    @property
    def expert_tasks(self) -> Path:
        return self.root / "expert" / "tasks.jsonl"

    @property
    def rationales_jsonl(self) -> Path:
        return self.root / "rationales" / "rationales.jsonl"

    @property
    def records_jsonl(self) -> Path:
        """D_Rtn with every row's subgraph: what the students train on."""
        return self.root / "kg" / "records.jsonl"

    def seed_dir(self, seed: int) -> Path:
        return self.root / f"seed{seed}"


# ---- the stages: each a function of (config, paths, its own arguments, out); build_stages binds them ----
def expert_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """D_exp: the expert's trajectories over procedural or real ALFRED tasks."""
    from deder_training.data import expert_dataset
    from deder_training.data.task_sources import alfred_tasks, parse_task_source

    kind, where = parse_task_source(config.tasks)
    tasks = None
    if kind == "alfred":
        tasks, counts = alfred_tasks(where, config.n_trajectories, seed=config.seed, max_steps=config.max_steps,
                                     human_per_task=config.human_per_task)
        print(f"[expert] ALFRED trials {counts}: {len(tasks)} episodes")
        if not tasks:
            raise ValueError(f"{where}: no ALFRED trial the expert solves ({counts})")
    expert_dataset.build_expert_dataset(out, n_trajectories=len(tasks) if tasks else config.n_trajectories,
                                        seed=config.seed, tasks=tasks)


def categories_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """The four evaluation categories, disjoint from D_exp's tasks where the paper says so."""
    from deder_training.data import categories

    categories.build_and_save(out, paths.expert_jsonl, sizes=config.category_sizes, seed=config.seed)


def rationales_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """D_Rtn from the teacher; a dataset the critic accepted nothing of stops the run here, unfinished."""
    from deder_training.rationales.build import (
        MANIFEST_FILE,
        EmptyDataset,
        build_rationale_dataset,
        empty_dataset_message,
    )

    path = build_rationale_dataset(paths.expert_jsonl, out, teacher_config=teacher_config(config),
                                   config={"wave": config.teacher_concurrency if config.teacher == "openai" else 1})
    summary = json.loads((path.parent / MANIFEST_FILE).read_text())["summary"]
    if summary["transitions"] and not summary["accepted"]:
        raise EmptyDataset(empty_dataset_message(summary))


def kg_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """Every D_Rtn row with the retrieved subgraph g its step saw (the KG replayed over D_exp)."""
    subgraphs = attach_subgraphs(read_jsonl(paths.expert_jsonl), KGConfig(**config.kg))
    with open(out / "records.jsonl", "w") as f:
        for row in read_jsonl(paths.rationales_jsonl):
            row["subgraph"] = subgraphs[(row["episode"], row["step"])]
            f.write(json.dumps(row, sort_keys=True) + "\n")


def distill_config(config: PipelineConfig, out: Path, seed: int):
    """The DistillConfig of a training stage of seed ``seed`` writing to ``out``."""
    from deder_reasoner_node.configuration_reasoner import ReasonerConfig

    from deder_training.learning import distill

    return distill.DistillConfig(size=config.size, seed=seed, reasoner_steps=config.reasoner_steps,
                                 planner_steps=config.planner_steps, batch_size=config.batch_size,
                                 copy_pretrain_steps=config.copy_pretrain_steps,
                                 lr=config.lr, lr_schedule=config.lr_schedule, output_dir=str(out),
                                 device=config.device, save_every=config.checkpoint_every,
                                 grad_accum=config.grad_accum, mixed_precision=config.mixed_precision,
                                 reasoner=ReasonerConfig(prompt_length=config.prompt_length,
                                                         ground_task=config.ground_task,
                                                         rationale_weights=slot_weights(config)))


def training_records(paths: RunPaths, round_files: Sequence[Path]) -> list[dict]:
    """D_Rtn plus the rows of the aggregation rounds so far."""
    rows = read_jsonl(paths.records_jsonl)
    for path in round_files:
        rows += read_jsonl(path)
    return rows


def reasoner_stage(config: PipelineConfig, paths: RunPaths, seed: int, round_files: Sequence[Path],
                   init: Path | None, out: Path) -> None:
    """Φ_R on D_Rtn (and the rounds' rows), from scratch or continuing from ``init``."""
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.learning import distill, workers

    cfg = distill_config(config, out, seed)
    if init is not None:
        cfg.reasoner_steps = config.dagger_reasoner_steps
    start = ReasoningPolicy.from_pretrained(init) if init is not None else None
    policy = distill.train_reasoning_policy(training_records(paths, round_files), cfg, init=start)
    if workers.current(config.device).main:
        policy.save_pretrained(out / "final", *policy.provenance)


def planner_stage(config: PipelineConfig, paths: RunPaths, seed: int, round_files: Sequence[Path],
                  init: Path | None, out: Path) -> None:
    """Φ_P on the rationales the Φ_R beside it generates, from scratch or continuing from ``init``."""
    from deder_planner_node.modeling_planner import PlanningPolicy
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.learning import distill, workers

    cfg = distill_config(config, out, seed)
    if init is not None:
        cfg.planner_steps = config.dagger_planner_steps
    reasoning = ReasoningPolicy.from_pretrained(out.parent / "reasoner" / "final")
    start = PlanningPolicy.from_pretrained(init) if init is not None else None
    policy = distill.train_planning_policy(training_records(paths, round_files), reasoning, cfg, init=start)
    if workers.current(config.device).main:
        policy.save_pretrained(out / "final", *policy.provenance)


def aggregate_stage(config: PipelineConfig, paths: RunPaths, seed: int, round_index: int,
                    student: tuple[Path, Path], out: Path) -> None:
    """One aggregation round's rows: the student rolled out, its states labelled (deder_training.data.dagger)."""
    from deder_training.data import dagger
    from deder_training.evaluation import harness as evaluation

    tasks = dagger.round_tasks(paths.expert_tasks, config.dagger_fresh_tasks, config.seed, round_index)
    factory = evaluation.checkpoint_factory(*student, KGConfig(**config.kg), constrained=True)
    dagger.build_round(out, factory, tasks, round_index, beta=config.dagger_beta, seed=seed,
                       max_steps=config.max_steps, teacher=teacher_config(config))


def eval_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """SR / GC of every seed's final policy on the four categories, with the expert and random beside them."""
    from deder_training.data import categories
    from deder_training.evaluation import harness as evaluation

    kg_config = KGConfig(**config.kg)
    checkpoints = {s: policy_parts(paths.seed_dir(s), config.dagger_rounds) for s in config.train_seeds}
    for constrained, where in (("off", out), ("on", out / "constrained")):
        if config.constrained in (constrained, "both"):
            evaluation.evaluate_checkpoints(checkpoints, paths.stage("categories"), where, max_steps=config.max_steps,
                                            kg_config=kg_config, limit=config.eval_limit,
                                            constrained=constrained == "on", workers=config.eval_workers)
    for r in range(config.dagger_rounds if config.eval_rounds else 0):  # the earlier rounds' policies
        earlier = {s: policy_parts(paths.seed_dir(s), r) for s in config.train_seeds}
        evaluation.evaluate_checkpoints(earlier, paths.stage("categories"), out / "rounds" / f"round{r}",
                                        max_steps=config.max_steps, kg_config=kg_config,
                                        limit=config.eval_limit, constrained=True, workers=config.eval_workers)
    # The harness's reference points on the very same tasks: the expert (SR 100) and random (near 0).
    cats = {name: evaluation.spread_subset(tasks, config.eval_limit)
            for name, tasks in categories.load_categories(paths.stage("categories")).items()}
    for name in ("expert", "random"):
        evaluation.evaluate_categories(evaluation.make_policy_factory(name), cats, out / "reference" / name,
                                       seeds=list(config.train_seeds), max_steps=config.max_steps,
                                       config={"policy": name})


def build_stages(config: PipelineConfig) -> list[tuple[Stage, Path]]:
    """The ordered stages of the main job and their output folders (each stage's function bound to the
    run's config and paths; its fingerprint from the config it reads)."""
    paths = RunPaths(Path(config.out))
    kg_config = KGConfig(**config.kg)
    bind = lambda fn, *args: partial(fn, config, paths, *args)  # noqa: E731
    data = {"seed": config.seed}
    source = {} if config.tasks == "procgen" else {"tasks": config.tasks, "human_per_task": config.human_per_task,
                                                   "max_steps": config.max_steps}
    stages = [
        (Stage("expert", {**data, "n": config.n_trajectories, **source}, (), bind(expert_stage)),
         paths.stage("expert")),
        (Stage("categories", {**data, "sizes": config.category_sizes}, (paths.expert_jsonl,), bind(categories_stage)),
         paths.stage("categories")),
        (Stage("rationales", teacher_fingerprint(config), (paths.expert_jsonl,), bind(rationales_stage)),
         paths.stage("rationales")),
        # The resolved KGConfig, defaults included: a changed default (say, the pinned relations) redoes g.
        (Stage("kg", {"kg": asdict(kg_config)}, (paths.expert_jsonl, paths.rationales_jsonl), bind(kg_stage)),
         paths.stage("kg")),
    ]

    def fingerprint(phase: str, seed: int, steps: int) -> dict:
        """The whole DistillConfig of a training stage (DistillConfig.fingerprint), its step count set."""
        cfg = distill_config(config, paths.root, seed)
        setattr(cfg, f"{phase}_steps", steps)
        return cfg.fingerprint(phase)

    finals = []
    round_config = {"beta": config.dagger_beta, "fresh_tasks": config.dagger_fresh_tasks, "teacher": config.teacher,
                    "max_steps": config.max_steps, "kg": asdict(kg_config)}
    records = paths.records_jsonl
    for seed in config.train_seeds:
        run_dir = paths.seed_dir(seed)
        stages.append((Stage(f"reasoner (seed {seed})", fingerprint("reasoner", seed, config.reasoner_steps),
                             (records,), bind(reasoner_stage, seed, (), None), parallel=True), run_dir / "reasoner"))
        stages.append((Stage(f"planner (seed {seed})", fingerprint("planner", seed, config.planner_steps),
                             (records, run_dir / "reasoner" / "final"), bind(planner_stage, seed, (), None),
                             parallel=True), run_dir / "planner"))
        round_files: list[Path] = []
        for r in range(1, config.dagger_rounds + 1):
            student = policy_parts(run_dir, r - 1)
            here = run_dir / f"round{r}"
            stages.append((Stage(f"aggregate (seed {seed}, round {r})", {**round_config, "seed": seed, "round": r},
                                 (paths.expert_tasks, *student), bind(aggregate_stage, seed, r, student)),
                           here / "aggregate"))
            round_files = [*round_files, here / "aggregate" / "records.jsonl"]
            stages.append((Stage(f"reasoner (seed {seed}, round {r})",
                                 fingerprint("reasoner", seed, config.dagger_reasoner_steps),
                                 (records, *round_files, student[0]),
                                 bind(reasoner_stage, seed, tuple(round_files), student[0]), parallel=True),
                           here / "reasoner"))
            stages.append((Stage(f"planner (seed {seed}, round {r})",
                                 fingerprint("planner", seed, config.dagger_planner_steps),
                                 (records, *round_files, here / "reasoner" / "final", student[1]),
                                 bind(planner_stage, seed, tuple(round_files), student[1]), parallel=True),
                           here / "planner"))
        finals += policy_parts(run_dir, config.dagger_rounds)
    stages.append((Stage("eval", {"train_seeds": list(config.train_seeds), "max_steps": config.max_steps,
                                  "limit": config.eval_limit, "constrained": config.constrained,
                                  "eval_rounds": config.eval_rounds},
                         (paths.stage("categories"), *finals), bind(eval_stage)), paths.stage("eval")))
    return stages


def slot_weights(config: PipelineConfig) -> tuple[float, ...] | None:
    """PipelineConfig.rationale_weights in QUERIES order (None: unweighted, the paper's L_Rtn)."""
    if not config.rationale_weights:
        return None
    from deder_msgs_py.prompts import QUERY_NAMES

    return tuple(float(config.rationale_weights.get(name, 1.0)) for name in QUERY_NAMES)


def teacher_config(config: PipelineConfig) -> dict:
    """The TeacherConfig fields of the run's teacher (the key is left to the environment)."""
    if config.teacher == "oracle":
        return {"kind": "oracle"}
    out = {"kind": config.teacher, "model": config.teacher_model}
    if config.teacher == "openai":
        out.update(base_url=config.teacher_base_url, concurrency=config.teacher_concurrency)
    return out


def teacher_fingerprint(config: PipelineConfig) -> dict:
    """What makes the rationale stage's output: the teacher's kind and model (not its URL or key)."""
    if config.teacher == "oracle":
        return {"teacher": "oracle"}
    from deder_training.teachers.config import TeacherConfig

    resolved = TeacherConfig.from_dict(teacher_config(config))
    model = resolved.resolved_model() if config.teacher == "openai" else resolved.model
    return {"teacher": config.teacher, "model": model, "wave": config.teacher_concurrency}


def run_pipeline(config: PipelineConfig, log: Callable[[str], None] = print) -> Path:
    """Run (or resume) every stage; returns the evaluation folder.

    Under ``torchrun`` / ``accelerate launch`` (deder_training.learning.workers) every worker trains Φ_R and Φ_P
    data-parallel; the data stages, the aggregation rollouts, the export and the evaluation run on the
    main process while the others wait, and the other workers stop after the last training stage.
    """
    import torch

    from deder_training.learning import workers
    from deder_training.learning.threads import resolve_threads

    team = workers.current(config.device)
    threads = resolve_threads(config.threads)
    if config.threads == "auto" and team.local_world > 1:  # the free cores shared by this machine's workers
        threads = max(1, threads // team.local_world)
    torch.set_num_threads(threads)
    say = log if team.main else (lambda _msg: None)
    say(f"torch threads: {threads}" + (" (auto: the cores free now)" if config.threads == "auto" else "")
        + (f"; {team.world} data-parallel workers" if team.world > 1 else ""))
    root = Path(config.out)
    stages = build_stages(config)
    if team.main:
        root.mkdir(parents=True, exist_ok=True)
        (root / "pipeline_config.json").write_text(json.dumps(asdict(config), indent=2, default=str))
    last_parallel = max((i for i, (stage, _) in enumerate(stages) if stage.parallel), default=-1)
    for i, (stage, out) in enumerate(stages):
        together = team.world > 1 and i <= last_parallel  # the other workers are still there
        if not team.main and not together:
            break  # what is left (export, evaluation) is the main process's
        if stage.name == "eval" and team.main:  # every seed's policy is trained: export it before evaluating
            for seed in config.train_seeds:
                export_policy(root / f"seed{seed}", KGConfig(**config.kg), config.dagger_rounds)
        if stage.parallel and together:
            run_stage(stage, out, log=say, team=team)
        else:
            if team.main:
                run_stage(stage, out, log=say)
            if together:
                team.barrier()
    workers.finish()
    if not team.main:
        return stages[-1][1]
    results = stages[-1][1] / ("constrained" if config.constrained != "off" else "")
    say(f"results: {results / 'results.json'} and sr_gc.png; serve the policy with "
        f"`deder up --checkpoint {root / f'seed{config.train_seeds[0]}' / 'policy'}`")
    return stages[-1][1]
