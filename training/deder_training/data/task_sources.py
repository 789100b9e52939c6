"""Where D_exp's tasks come from: ``procgen`` (the embedded default) or real ALFRED trials.

``alfred:DIR`` reads ALFRED's json_2.1.0 layout (``DIR/<task folder>/<trial>/traj_data.json``, e.g.
``../shared/data/alfred/json_2.1.0/train``): each trial's real initial placement and PDDL goal
(``sim/alfred_traj.py``). Trials are drawn in a seeded order, those in the Unseen Environment scenes are
skipped, and a trial is kept only where the expert wins it with Table A.6 plans (as ALFRED kept only
the trajectories its planner completed). Each kept trial gives one episode with the templated goal and
``human_per_task`` more with its human ``task_desc`` annotations as the task description (the same goal
and initial state; ALFRED has about three annotations per trial, taken in turn across trials).
"""

from __future__ import annotations

import dataclasses
import random
from pathlib import Path

from deder_msgs_py.serving import DEFAULT_MAX_STEPS
from tqdm import tqdm

from deder_training.sim.task import Task

PROCGEN = "procgen"


def parse_task_source(spec: str) -> tuple[str, Path | None]:
    """``procgen`` -> ("procgen", None); ``alfred:DIR`` -> ("alfred", DIR). Raises ValueError otherwise."""
    kind, sep, where = str(spec).partition(":")
    if kind == PROCGEN and not sep:
        return PROCGEN, None
    if kind == "alfred" and where:
        return "alfred", Path(where)
    raise ValueError(f"task source must be 'procgen' or 'alfred:DIR' (ALFRED's json_2.1.0/<split> folder), "
                     f"got {spec!r}")


def alfred_trial_files(directory: Path) -> list[Path]:
    """Every ``traj_data.json`` under an ALFRED split folder, sorted; a clear error when there is none."""
    if not directory.is_dir():
        raise FileNotFoundError(f"ALFRED folder not found: {directory}")
    files = sorted(directory.glob("*/*/traj_data.json"))
    if not files:
        raise FileNotFoundError(f"no */*/traj_data.json under {directory} (expected ALFRED's json_2.1.0/<split>)")
    return files


def with_human_descriptions(task: Task, count: int, turn: int) -> list[Task]:
    """``task`` (templated goal) followed by up to ``count`` copies described by its human annotations,
    starting at annotation ``turn`` (mod their number) so that trials use different annotators."""
    anns = [a for a in task.annotations if a.strip()]
    out = [task]
    for k in range(min(count, len(anns))):
        text = anns[(turn + k) % len(anns)].strip()
        out.append(dataclasses.replace(task, task_id=f"{task.task_id}#human{(turn + k) % len(anns)}",
                                       description=text))
    return out


def alfred_tasks(directory: Path, n_trials: int, seed: int = 0, max_steps: int = DEFAULT_MAX_STEPS, human_per_task: int = 1,
                 progress: bool = True) -> tuple[list[Task], dict[str, int]]:  # fmt: skip
    """The D_exp tasks of ``n_trials`` expert-solvable ALFRED trials (each with its human descriptions)
    and counts of what was read, rejected and left out."""
    from deder_training.data.expert_dataset import HOLDOUT_SCENES, expert_solves
    from deder_training.sim.alfred_traj import load_trajectory
    from deder_training.sim.alfworld_games import TaskRejected

    files = alfred_trial_files(directory)
    random.Random(f"alfred-trials:{seed}").shuffle(files)
    counts = {"read": 0, "rejected": 0, "holdout_scene": 0, "expert_failed": 0, "kept": 0}
    tasks: list[Task] = []
    bar = tqdm(total=n_trials, desc="ALFRED trials", unit="trial", disable=not progress)
    for path in files:
        if counts["kept"] >= n_trials:
            break
        counts["read"] += 1
        try:
            task = load_trajectory(path)
        except TaskRejected:
            counts["rejected"] += 1
            continue
        if task.scene in HOLDOUT_SCENES:
            counts["holdout_scene"] += 1
            continue
        if not expert_solves(task, max_steps):
            counts["expert_failed"] += 1
            continue
        tasks += with_human_descriptions(task, human_per_task, counts["kept"])
        counts["kept"] += 1
        bar.update()
    bar.close()
    return tasks, counts
