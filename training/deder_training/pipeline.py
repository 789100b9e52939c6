"""The main job, ``deder pipeline``: D_exp -> D_Rtn -> Φ_R -> Φ_P -> evaluation on the four categories.

Each stage is resumable (``deder_training.stages``): a rerun skips finished stages whose config and inputs
are unchanged, and the training stages resume from their last checkpoint.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from copy import deepcopy
from dataclasses import asdict, replace
from functools import partial
from pathlib import Path

from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import KGConfig
from tqdm.auto import tqdm

from deder_training.evaluation.policy_dir import export_policy, policy_parts
from deder_training.pipeline_config import PipelineConfig
from deder_training.run_paths import RunPaths
from deder_training.stages import Stage, run_stage

#: Named budgets of ``deder pipeline --preset``: the PipelineConfig values a preset sets, by dotted field
#: name (flags given on the command line still win). ``long``: the default, then one on-policy aggregation
#: round over D_exp's tasks and as many fresh ones, every round evaluated (about 75 minutes on the 2-core
#: CPU; docs/RESULTS.md).
PRESETS: dict[str, dict] = {
    "default": {},
    "long": {"dagger.rounds": 1, "dagger.fresh_tasks": 312, "eval.rounds": True},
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


# ---- the stages: each a function of (config, paths, its own arguments, out); build_stages binds them ----
def expert_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """D_exp: the expert's trajectories over procedural or real ALFRED tasks."""
    from deder_training.data import expert_dataset
    from deder_training.data.task_sources import alfred_tasks, parse_task_source

    data = config.data
    kind, where = parse_task_source(data.tasks)
    tasks = None
    if kind == "alfred":
        tasks, counts = alfred_tasks(where, data.n_trajectories, seed=config.seed, max_steps=config.max_steps,
                                     human_per_task=data.human_per_task)
        print(f"[expert] ALFRED trials {counts}: {len(tasks)} episodes")
        if not tasks:
            raise ValueError(f"{where}: no ALFRED trial the expert solves ({counts})")
    expert_dataset.build_expert_dataset(out, n_trajectories=len(tasks) if tasks else data.n_trajectories,
                                        seed=config.seed, tasks=tasks)


def categories_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """The four evaluation categories, disjoint from D_exp's tasks where the paper says so."""
    from deder_training.data import categories

    categories.build_and_save(out, paths.expert_jsonl, sizes=config.eval.category_sizes, seed=config.seed)


def rationales_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """D_Rtn from the teacher; a dataset the critic accepted nothing of stops the run here, unfinished."""
    from deder_training.rationales.build import (
        MANIFEST_FILE,
        EmptyDataset,
        build_rationale_dataset,
        empty_dataset_message,
    )

    teacher = config.teacher
    construction = replace(config.rationales, wave=teacher.concurrency if teacher.kind == "openai" else 1)
    path = build_rationale_dataset(paths.expert_jsonl, out, teacher_config=teacher, config=construction)
    summary = json.loads((path.parent / MANIFEST_FILE).read_text())["summary"]
    if summary["transitions"] and not summary["accepted"]:
        raise EmptyDataset(empty_dataset_message(summary))


def goal_reader_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """The goal reader, trained on the ALFRED split's annotations (deder goals train; docs/goal_reader.md)."""
    from deder_training.goals.reader_job import train_reader
    from deder_training.learning.threads import resolve_threads

    split = Path(config.data.tasks.partition(":")[2])  # alfred:DIR (DataConfig checked it)
    train_reader(split, out, config.data.goal_reader, config.seed, threads=resolve_threads(config.threads))


def kg_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """Every D_Rtn row with the retrieved subgraph g its step saw (the KG replayed over D_exp)."""
    subgraphs = attach_subgraphs(read_jsonl(paths.expert_jsonl), config.kg, progress=config.train.progress)
    with open(out / "records.jsonl", "w") as f:
        for row in read_jsonl(paths.rationales_jsonl):
            row["subgraph"] = subgraphs[(row["episode"], row["step"])]
            f.write(json.dumps(row, sort_keys=True) + "\n")


def distill_config(config: PipelineConfig, out: Path, seed: int, steps: dict[str, int] | None = None):
    """The DistillConfig of a training stage of seed ``seed`` writing to ``out`` (``steps``: the
    aggregation rounds' step counts by phase instead of the first training's)."""
    updates = {f"{phase}_steps": n for phase, n in (steps or {}).items()}
    return replace(deepcopy(config.train), seed=seed, output_dir=str(out), **updates)


def round_steps(config: PipelineConfig, phase: str) -> dict[str, int]:
    """An aggregation round's step count of ``phase`` (reasoner or planner), for distill_config."""
    return {phase: getattr(config.dagger, f"{phase}_steps")}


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

    cfg = distill_config(config, out, seed, round_steps(config, "reasoner") if init is not None else None)
    start = ReasoningPolicy.from_pretrained(init) if init is not None else None
    policy = distill.train_reasoning_policy(training_records(paths, round_files), cfg, init=start)
    if workers.current(config.train.device).main:
        policy.save_pretrained(out / "final", *policy.provenance)


def planner_stage(config: PipelineConfig, paths: RunPaths, seed: int, round_files: Sequence[Path],
                  init: Path | None, out: Path) -> None:
    """Φ_P on the rationales the Φ_R beside it generates, from scratch or continuing from ``init``."""
    from deder_planner_node.modeling_planner import PlanningPolicy
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.learning import distill, workers

    cfg = distill_config(config, out, seed, round_steps(config, "planner") if init is not None else None)
    reasoning = ReasoningPolicy.from_pretrained(out.parent / "reasoner" / "final")
    start = PlanningPolicy.from_pretrained(init) if init is not None else None
    policy = distill.train_planning_policy(training_records(paths, round_files), reasoning, cfg, init=start)
    if workers.current(config.train.device).main:
        policy.save_pretrained(out / "final", *policy.provenance)


def run_reader(config: PipelineConfig, paths: RunPaths):
    """The run's own goal reader where it trains one (human instructions are then read as served), else None."""
    if not config.data.trains_reader:
        return None
    from deder_kg_node.goal_reader import GoalReader

    return GoalReader.load(paths.reader_dir)


def aggregate_stage(config: PipelineConfig, paths: RunPaths, seed: int, round_index: int,
                    student: tuple[Path, Path], out: Path) -> None:
    """One aggregation round's rows: the student rolled out, its states labelled (deder_training.data.dagger)."""
    from deder_training.data import dagger
    from deder_training.evaluation import harness as evaluation

    tasks = dagger.round_tasks(paths.expert_tasks, config.dagger.fresh_tasks, config.seed, round_index)
    served = config.serving().overridden({"constrained": True})[0]  # the rollouts play what is served
    factory = evaluation.checkpoint_factory(*student, config.kg, **served.factory_kwargs(),
                                            goal_reader=run_reader(config, paths))
    dagger.build_round(out, factory, tasks, round_index, beta=config.dagger.beta, seed=seed,
                       max_steps=config.max_steps, teacher=config.teacher, executor=config.eval.executor)


def eval_stage(config: PipelineConfig, paths: RunPaths, out: Path) -> None:
    """SR / GC of every seed's final policy on the four categories, with the expert and random beside them."""
    from deder_training.data import categories
    from deder_training.evaluation import harness as evaluation

    kg_config, ev = config.kg, config.eval
    reader = run_reader(config, paths)
    serving = config.serving()  # as exported beside each seed's policy (seeds aside)
    checkpoints = {s: policy_parts(paths.seed_dir(s), config.dagger.rounds) for s in config.train_seeds}
    for constrained, where in (("off", out), ("on", out / "constrained")):
        if ev.constrained in (constrained, "both"):
            served, _ = serving.overridden({"constrained": constrained == "on"})
            evaluation.evaluate_checkpoints(checkpoints, paths.stage("categories"), where, served,
                                            kg_config=kg_config, limit=ev.limit, workers=ev.workers,
                                            goal_reader=reader)
    for r in range(config.dagger.rounds if ev.rounds else 0):  # the earlier rounds' policies
        earlier = {s: policy_parts(paths.seed_dir(s), r) for s in config.train_seeds}
        evaluation.evaluate_checkpoints(earlier, paths.stage("categories"), out / "rounds" / f"round{r}",
                                        serving.overridden({"constrained": True})[0], kg_config=kg_config,
                                        limit=ev.limit, workers=ev.workers, goal_reader=reader)
    # The harness's reference points on the very same tasks: the expert (SR 100) and random (near 0).
    cats = {name: evaluation.spread_subset(tasks, ev.limit)
            for name, tasks in categories.load_categories(paths.stage("categories")).items()}
    for name in ("expert", "random"):
        evaluation.evaluate_categories(evaluation.make_policy_factory(name), cats, out / "reference" / name,
                                       seeds=list(config.train_seeds), max_steps=config.max_steps,
                                       config={"policy": name}, executor=ev.executor)


def build_stages(config: PipelineConfig) -> list[tuple[Stage, Path]]:
    """The ordered stages of the main job and their output folders (each stage's function bound to the
    run's config and paths; its fingerprint from the config it reads)."""
    paths = RunPaths(Path(config.out))
    bind = lambda fn, *args: partial(fn, config, paths, *args)  # noqa: E731
    stages = [
        (Stage("expert", config.data.fingerprint(config.seed, config.max_steps), (), bind(expert_stage)),
         paths.stage("expert")),
        (Stage("categories", {"seed": config.seed, "sizes": config.eval.category_sizes}, (paths.expert_jsonl,),
               bind(categories_stage)), paths.stage("categories")),
        (Stage("rationales", config.rationales_fingerprint(), (paths.expert_jsonl,), bind(rationales_stage)),
         paths.stage("rationales")),
        # The resolved KGConfig, defaults included: a changed default (say, the pinned relations) redoes g.
        (Stage("kg", {"kg": asdict(config.kg)}, (paths.expert_jsonl, paths.rationales_jsonl), bind(kg_stage)),
         paths.stage("kg")),
    ]
    if config.data.trains_reader:
        reader = {"tasks": config.data.tasks, "model": config.data.goal_reader, "seed": config.seed}
        stages.append((Stage("goal reader", reader, (), bind(goal_reader_stage)), paths.stage("goal_reader")))

    def fingerprint(phase: str, seed: int, steps: dict[str, int] | None = None) -> dict:
        """The whole DistillConfig of a training stage (DistillConfig.fingerprint)."""
        return distill_config(config, paths.root, seed, steps).fingerprint(phase)

    finals = []
    round_config = {**config.dagger.fingerprint(), "teacher": config.teacher.fingerprint(),
                    "max_steps": config.max_steps, "kg": asdict(config.kg),  # the rollouts play what is served:
                    "executor": config.eval.executor, "rules": config.eval.rules, "afford": config.eval.afford}
    records = paths.records_jsonl
    reader_dir = (paths.reader_dir,) if config.data.trains_reader else ()
    for seed in config.train_seeds:
        run_dir = paths.seed_dir(seed)
        stages.append((Stage(f"reasoner (seed {seed})", fingerprint("reasoner", seed),
                             (records,), bind(reasoner_stage, seed, (), None), parallel=True), run_dir / "reasoner"))
        stages.append((Stage(f"planner (seed {seed})", fingerprint("planner", seed),
                             (records, run_dir / "reasoner" / "final"), bind(planner_stage, seed, (), None),
                             parallel=True), run_dir / "planner"))
        round_files: list[Path] = []
        for r in range(1, config.dagger.rounds + 1):
            student = policy_parts(run_dir, r - 1)
            here = run_dir / f"round{r}"
            stages.append((Stage(f"aggregate (seed {seed}, round {r})", {**round_config, "seed": seed, "round": r},
                                 (paths.expert_tasks, *student, *reader_dir), bind(aggregate_stage, seed, r, student)),
                           here / "aggregate"))
            round_files = [*round_files, here / "aggregate" / "records.jsonl"]
            stages.append((Stage(f"reasoner (seed {seed}, round {r})",
                                 fingerprint("reasoner", seed, round_steps(config, "reasoner")),
                                 (records, *round_files, student[0]),
                                 bind(reasoner_stage, seed, tuple(round_files), student[0]), parallel=True),
                           here / "reasoner"))
            stages.append((Stage(f"planner (seed {seed}, round {r})",
                                 fingerprint("planner", seed, round_steps(config, "planner")),
                                 (records, *round_files, here / "reasoner" / "final", student[1]),
                                 bind(planner_stage, seed, tuple(round_files), student[1]), parallel=True),
                           here / "planner"))
        finals += policy_parts(run_dir, config.dagger.rounds)
    stages.append((Stage("eval", {**config.eval.fingerprint(), "train_seeds": list(config.train_seeds),
                                  "max_steps": config.max_steps},
                         (paths.stage("categories"), *finals, *reader_dir), bind(eval_stage)), paths.stage("eval")))
    return stages


def run_pipeline(config: PipelineConfig, log: Callable[[str], None] = print) -> Path:
    """Run (or resume) every stage; returns the evaluation folder.

    Under ``torchrun`` / ``accelerate launch`` (deder_training.learning.workers) every worker trains Φ_R and Φ_P
    data-parallel; the data stages, the aggregation rollouts, the export and the evaluation run on the
    main process while the others wait, and the other workers stop after the last training stage.
    """
    import torch

    from deder_training.learning import workers
    from deder_training.learning.threads import resolve_threads

    team = workers.current(config.train.device)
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
        (root / "pipeline_config.json").write_text(json.dumps(config.to_dict(), indent=2, default=str))
    last_parallel = max((i for i, (stage, _) in enumerate(stages) if stage.parallel), default=-1)
    for i, (stage, out) in enumerate(stages):
        together = team.world > 1 and i <= last_parallel  # the other workers are still there
        if not team.main and not together:
            break  # what is left (export, evaluation) is the main process's
        if stage.name == "eval" and team.main:  # every seed's policy is trained: export it before evaluating
            for seed in config.train_seeds:
                export_policy(root / f"seed{seed}", config.kg, config.serving(seed), config.dagger.rounds,
                              reader=Path("..") / ".." / "goal_reader" / "reader" if config.data.trains_reader else None)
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
    results = stages[-1][1] / ("constrained" if config.eval.constrained != "off" else "")
    say(f"results: {results / 'results.json'} and sr_gc.png; serve the policy with "
        f"`deder up --checkpoint {root / f'seed{config.train_seeds[0]}' / 'policy'}`")
    return stages[-1][1]
