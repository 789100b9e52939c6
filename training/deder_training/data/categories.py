"""The paper's four evaluation categories (App. A "Expert Dataset and Evaluation Task Settings").

* ``train``: the tasks of the expert dataset, identical.
* ``seen``: the same tasks, but every task-IRRELEVANT object is randomly re-placed (task-relevant objects:
  the target, the movable receptacle, the lamp, and the knives of a sliced goal keep their receptacles).
* ``unseen_spatial``: scenes of the expert data, ALL objects randomly re-placed, and each task either has
  a new description (another ALFWorld template of a training goal) or a new goal, hence an optimal plan
  not in Train; no (scene, goal, description) of Train appears.
* ``unseen_environment``: tasks in the held-out scenes (``HOLDOUT_SCENES``), never in the expert data.

Re-placement draws a compatible receptacle type, then an instance; a goal object never starts in the goal
receptacle. As for D_exp, a drawn task is kept only when the expert wins it in ``max_steps`` (ALFRED kept
only planner-solved trajectories); a rejected draw is retried with fresh randomness.
"""

from __future__ import annotations

import json
import random
from dataclasses import dataclass, field, replace
from pathlib import Path

from deder_msgs_py.hashing import sha256_file
from deder_msgs_py.serving import DEFAULT_MAX_STEPS
from tqdm import tqdm

from deder_training.data.expert_dataset import HOLDOUT_SCENES, expert_solves, solvable_tasks
from deder_training.data.task_io import read_tasks, write_tasks
from deder_training.sim.procgen import (
    LAMP_SURFACES,
    LAMPS,
    describe_goal,
    feasible_goals,
    place_objects,
    task_rng,
    template_count,
)
from deder_training.sim.scenes import default_catalog
from deder_training.sim.task import ObjectSpec, Task

#: The evaluation categories, in the paper's order: the one spelling every module, flag and file uses.
CATEGORIES = ("train", "seen", "unseen_spatial", "unseen_environment")
#: Tasks per category in the paper (App. A).
DEFAULT_SIZES = {"train": 312, "seen": 528, "unseen_spatial": 1415, "unseen_environment": 58}
#: A category as tables and plots name it.
LABELS = {"train": "Train", "seen": "Seen", "unseen_spatial": "Unseen Spatial", "unseen_environment": "Unseen Environment"}
_RETRIES = 20


@dataclass
class CategoryConfig:
    """How to build the categories."""

    train_tasks: list[Task]
    """The expert dataset's tasks (Train is these, identical)."""
    sizes: dict = field(default_factory=lambda: dict(DEFAULT_SIZES))
    """Tasks per category; Train is capped at ``len(train_tasks)``."""
    seed: int = 0
    """Seed of every random re-placement and new goal."""
    holdout_scenes: tuple[str, ...] = HOLDOUT_SCENES
    """Scenes for Unseen Environment; none may occur in ``train_tasks``."""
    max_steps: int = DEFAULT_MAX_STEPS
    """Step limit the expert must solve each kept task within."""

    def __post_init__(self) -> None:
        unknown = set(self.sizes) - set(CATEGORIES)
        if unknown:
            raise ValueError(f"CategoryConfig.sizes: unknown categories {sorted(unknown)}; expected {CATEGORIES}")
        bad = {k: v for k, v in self.sizes.items() if not isinstance(v, int) or v < 0}
        if bad:
            raise ValueError(f"CategoryConfig.sizes: expected non-negative integers, got {bad}")
        if not self.train_tasks:
            raise ValueError("CategoryConfig.train_tasks: expected the expert dataset's tasks, got none")
        leaked = sorted({t.scene for t in self.train_tasks} & set(self.holdout_scenes))
        if leaked:
            raise ValueError(f"CategoryConfig: held-out scenes {leaked} occur in the expert data")


def relevant_ids(task: Task) -> set[str]:
    """Ids of the task-relevant objects: target, movable receptacle, lamp, knives of a sliced goal."""
    g = task.goal
    kinds = {g.object_target, g.mrecep_target, g.toggle_target} - {""}
    if g.object_sliced:
        kinds |= {"Knife", "ButterKnife"}
    return {o.object_id for o in task.objects if not o.is_receptacle and o.object_type in kinds}


def replace_objects(task: Task, rng: random.Random, keep: set[str]) -> tuple[ObjectSpec, ...]:
    """``task.objects`` with every object outside ``keep`` moved to a random compatible receptacle."""
    cat = default_catalog()
    by_type: dict[str, list[str]] = {}
    for o in task.objects:
        if o.is_receptacle:
            by_type.setdefault(o.object_type, []).append(o.object_id)
    goal_kinds = {task.goal.object_target, task.goal.mrecep_target}
    out = []
    for o in task.objects:
        if o.is_receptacle or o.object_id in keep:
            out.append(o)
            continue
        types = [t for t in LAMP_SURFACES if t in by_type] if o.object_type in LAMPS else \
            sorted(t for t in by_type if cat.can_contain(t, o.object_type))
        if o.object_type in goal_kinds:
            types = [t for t in types if t != task.goal.parent_target] or types
        if not types:
            out.append(o)  # nowhere else it fits: it stays
            continue
        out.append(replace(o, parent=rng.choice(by_type[rng.choice(types)]), container=None))
    return tuple(out)


def _solvable(task: Task, config: CategoryConfig) -> bool:
    return expert_solves(task, config.max_steps)


def _seen(config: CategoryConfig, train: list[Task], n: int) -> list[Task]:
    tasks = []
    for i in tqdm(range(n), desc="seen", unit="task"):
        base = train[i % len(train)]
        for attempt in range(_RETRIES):
            rng = task_rng(config.seed, "seen", i, attempt)
            cand = replace(base, task_id=f"seen/{i:05d}/{base.task_id}",
                           objects=replace_objects(base, rng, keep=relevant_ids(base)),
                           extra={**base.extra, "base_task": base.task_id, "category": "seen"})
            if _solvable(cand, config):
                tasks.append(cand)
                break
    return tasks


def _unseen_spatial(config: CategoryConfig, train: list[Task], n: int) -> list[Task]:
    cat = default_catalog()
    known = {(t.scene, t.goal, t.description) for t in train}
    train_goals = {(t.scene, t.goal) for t in train}
    tasks = []
    for i in tqdm(range(n), desc="unseen_spatial", unit="task"):
        base = train[i % len(train)]
        for attempt in range(_RETRIES):
            rng = task_rng(config.seed, "unseen_spatial", i, attempt)
            goal, variant = base.goal, rng.randrange(template_count(base.goal))
            if rng.random() < 0.5 or template_count(goal) == 1:  # a new goal: a new optimal plan
                options = [g for g in feasible_goals(cat, base.scene, base.task_type, goal.object_sliced)
                           if (base.scene, g) not in train_goals]
                if options:
                    goal = rng.choice(options)
                    variant = rng.randrange(template_count(goal))
            description = describe_goal(goal, variant)
            if (base.scene, goal, description) in known:
                continue
            objects = place_objects(cat, base.scene, goal, rng) if base.source == "procgen" or goal != base.goal \
                else replace_objects(base, rng, keep=set())
            cand = Task(task_id=f"unseen_spatial/{i:05d}", source=base.source, scene=base.scene, goal=goal,
                        description=description, objects=objects,
                        extra={"base_task": base.task_id, "category": "unseen_spatial", "template": variant})
            if _solvable(cand, config):
                tasks.append(cand)
                break
    return tasks


def build_categories(config: CategoryConfig) -> dict[str, list[Task]]:
    """Build the four categories: ``train``, ``seen``, ``unseen_spatial``, ``unseen_environment``."""
    sizes = {**DEFAULT_SIZES, **config.sizes}
    train = list(config.train_tasks)
    unseen_env, _ = solvable_tasks(sizes["unseen_environment"], config.seed, scenes=list(config.holdout_scenes),
                                   prefix="unseen_environment", max_steps=config.max_steps)
    return {
        "train": train[: sizes["train"]],
        "seen": _seen(config, train, sizes["seen"]),
        "unseen_spatial": _unseen_spatial(config, train, sizes["unseen_spatial"]),
        "unseen_environment": unseen_env,
    }


def build_and_save(out_dir: str | Path, expert_jsonl: str | Path, sizes: dict | None = None, seed: int = 0,
                   max_steps: int = DEFAULT_MAX_STEPS) -> Path:
    """Build the categories from the D_exp beside ``expert_jsonl`` (its ``tasks.jsonl``) and save them.

    Writes ``<category>.jsonl`` (one task per line) and ``manifest.json``; returns ``out_dir``.
    """
    expert_jsonl = Path(expert_jsonl)
    tasks_file = expert_jsonl.parent / "tasks.jsonl"
    if not tasks_file.exists():
        raise FileNotFoundError(f"{tasks_file} not found; build D_exp with build_expert_dataset first")
    config = CategoryConfig(read_tasks(tasks_file), sizes=dict(sizes or DEFAULT_SIZES), seed=seed,
                            max_steps=max_steps)
    cats = build_categories(config)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    hashes = {name: write_tasks(out / f"{name}.jsonl", tasks) for name, tasks in cats.items()}
    manifest = {"sizes": {k: len(v) for k, v in cats.items()}, "requested": {**DEFAULT_SIZES, **config.sizes},
                "seed": seed, "max_steps": max_steps, "holdout_scenes": list(config.holdout_scenes),
                "sha256": hashes, "expert_sha256": sha256_file(expert_jsonl) if expert_jsonl.exists() else ""}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return out


def load_categories(directory: str | Path, names: tuple[str, ...] = CATEGORIES) -> dict[str, list[Task]]:
    """Read categories saved by :func:`build_and_save`; raises FileNotFoundError naming a missing one."""
    directory = Path(directory)
    out = {}
    for name in names:
        path = directory / f"{name}.jsonl"
        if not path.exists():
            raise FileNotFoundError(f"{path} not found; run `deder data build --out {directory.parent}`")
        out[name] = read_tasks(path)
    return out
