"""SR and GC of any policy on real ALFWorld games (real initial states, ALFWorld's 50-step cap), with the
templated ALFWorld goal or a human ALFRED annotation as the task description."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from deder_msgs_py.serving import DEFAULT_MAX_STEPS

from deder_training.evaluation.harness import evaluate_categories, spread_subset
from deder_training.evaluation.policies import PolicyFactory
from deder_training.sim.alfworld_games import load_split
from deder_training.sim.task import Task

DESCRIPTIONS = ("templated", "human")


def with_description(tasks: list[Task], kind: str) -> list[Task]:
    """The tasks with ``kind`` descriptions: ALFWorld's templated goal, or the game's first human ALFRED
    annotation (deterministic; games without one keep the templated goal and are counted by the caller)."""
    if kind not in DESCRIPTIONS:
        raise ValueError(f"description kind must be one of {DESCRIPTIONS}, got {kind!r}")
    if kind == "templated":
        return list(tasks)
    out = []
    for task in tasks:
        human = next((a.strip() for a in task.annotations if a and a.strip()), "")
        out.append(dataclasses.replace(task, description=human) if human else task)
    return out


def evaluate_games(policy_factory: PolicyFactory, split_dir: str | Path, out_dir: str | Path,
                   descriptions: tuple[str, ...] = DESCRIPTIONS, seeds: tuple[int, ...] = (0,),
                   max_steps: int = DEFAULT_MAX_STEPS, config: dict | None = None, limit: int = 0,
                   executor: str = "agent", **scale_out) -> dict:
    """Evaluate on every solvable game under ``split_dir`` (``limit`` > 0: that many, spread over the
    split), once per description kind, ``executor`` grounding the plans (``scale_out``:
    evaluate_categories' ``workers`` / ``shard`` / ``builder``)."""
    tasks, rejected = load_split(split_dir)
    if not tasks:
        raise FileNotFoundError(f"no loadable ALFWorld games under {split_dir}")
    if limit > 0:
        config = {**(config or {}), "limit": limit, "n_solvable": len(tasks)}
        tasks = spread_subset(tasks, limit)
    runs = {f"{Path(split_dir).name} ({kind})": with_description(tasks, kind) for kind in descriptions}
    report = evaluate_categories(policy_factory, runs, out_dir, seeds, max_steps,
                                 {**(config or {}), "split": str(split_dir), "n_games": len(tasks),
                                  "rejected": dict(rejected)}, executor=executor, **scale_out)
    return report
