"""D_exp: the PDDL-rule expert rolled out into transitions (o_t, a_t, h), JSONL as docs/CONTRACTS.md says.

Tasks are procedural (all 7 types, cycling; 10% with a sliced target, as ALFRED's ``*_slice`` variants) over
the scenes outside the Unseen Environment hold-out. Like
ALFRED, which kept only the trajectories its planner completed, a drawn task enters D_exp only if the
expert wins it within ``max_steps`` using Table A.6 plans alone; the manifest counts the draws left out.
Every episode ends with the expert's ``End`` transition. Beside ``expert.jsonl``: ``tasks.jsonl`` (the
exact tasks, for the Train/Seen categories) and ``manifest.json`` (config, seed, sha256s, code version).
"""

from __future__ import annotations

import json
import subprocess
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from deder_kg_node.names import location_relation
from deder_msgs_py.hashing import sha256_file
from deder_msgs_py.serving import DEFAULT_MAX_STEPS
from tqdm import tqdm

from deder_training import __version__
from deder_training.data.expert import RuleExpert
from deder_training.data.expert_belief import name_type
from deder_training.data.task_io import write_tasks
from deder_training.sim.env import AlfredEnv
from deder_training.sim.lockstep import run_lockstep
from deder_training.sim.procgen import describe_goal, generate_tasks, template_count
from deder_training.sim.scenes import default_catalog
from deder_training.sim.task import Task

# ALFRED's valid_unseen scenes (one per room type): never in D_exp, they form Unseen Environment.
HOLDOUT_SCENES: tuple[str, ...] = ("FloorPlan10", "FloorPlan219", "FloorPlan308", "FloorPlan424")


@dataclass
class Episode:
    """One expert rollout: its D_exp rows and outcome."""

    rows: list[dict]
    won: bool
    steps: int  # plans sent before the goal was met (``End`` not counted)
    instance_gotos: int


def code_version() -> str:
    """Package version plus the git commit of this checkout when there is one."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        rev = ""
    return f"{__version__}+{rev}" if rev else __version__


def goal_text(task: Task) -> str:
    """The goal in ALFWorld's templated words: the task description when it is one of its goal's templates,
    else the goal's first template. A human instruction (``Move two credit cards to the seat of a chair``)
    gets the goal it stands for (``put two creditcard in armchair``), so the goal rationale says what is to
    be done in the same words for every task, and the run-time goal rules (``deder_task``) can
    read it whoever wrote the task."""
    own = task.description.strip().rstrip(".")
    templates = {describe_goal(task.goal, v).rstrip(".") for v in range(template_count(task.goal))}
    return own if own.lower() in templates else describe_goal(task.goal).rstrip(".")


def _oracle(env: AlfredEnv, expert: RuleExpert, task: Task) -> dict:
    """The ground-truth dict of one transition (read only by the oracle teacher)."""
    w, intent = env.state, expert.last
    here = w.entities[w.at_receptacle].type if w.at_receptacle is not None else ""
    holding = w.entities[w.holding].type if w.holding is not None else ""
    g = task.goal
    kinds = {g.object_target, g.mrecep_target, g.toggle_target} - {""}
    if g.object_sliced:
        kinds |= {"Knife", "ButterKnife"}
    relevant = set()
    for recep, objs in expert.belief.contents.items():
        rtype = expert.camel(name_type(recep))
        for o in objs:
            otype = expert.camel(name_type(o))
            if otype in kinds:
                rel = location_relation(rtype)  # the relation the KG itself writes for this receptacle
                relevant.add((otype, rel, rtype))
    target_object, target_receptacle = intent.target_object, intent.target_receptacle
    words = intent.plan.split() if intent.plan else []
    if len(words) == 3:  # an object-and-receptacle plan acts on exactly its own arguments
        target_object, target_receptacle = words[1], words[2]
    return {
        "goal_text": goal_text(task), "location": here, "holding": holding,
        "relevant": [list(r) for r in sorted(relevant)], "subgoal": intent.subgoal, "remaining": intent.remaining,
        "target_object": target_object, "target_receptacle": target_receptacle,
        "action_type": intent.plan.split()[0] if intent.plan else "",
    }


class _RecordingExpert:
    """The expert as a policy of the episode runner, writing a D_exp row per decision (with the oracle's
    view of the state it decided in)."""

    def __init__(self, env: AlfredEnv, task: Task, episode: int) -> None:
        self.env, self.task, self.episode = env, task, episode
        self.expert = RuleExpert(task.goal)
        self.rows: list[dict] = []
        self.history: list[str] = []

    def reset(self, task_description: str) -> None:
        """Nothing to reset: one recorder per episode."""

    def act(self, observation: str, final: bool = False) -> str:
        plan = self.expert.act(observation)  # also when won: the belief (and oracle) sees the last observation
        if final:
            plan = self.expert.last.plan = "End"  # the goal is met: the episode's last plan ends it
        task = self.task
        self.rows.append({
            "task_id": task.task_id, "episode": self.episode, "step": len(self.rows), "task": task.description,
            "task_type": task.task_type, "observation": observation, "plan": plan,
            "prev_plan": self.history[-1] if self.history else "", "history": list(self.history),
            "oracle": _oracle(self.env, self.expert, task),
        })
        self.history.append(plan)
        return plan


def run_expert_episode(task: Task, episode: int = 0, max_steps: int = DEFAULT_MAX_STEPS) -> Episode:
    """Roll the expert out on ``task`` (through the one episode runner, lockstep.run_lockstep); the rows
    follow the D_exp schema. The expert's own ``End`` is a row but not a step; after the winning step one
    more row, ``End``, is written from the last observation."""
    env = AlfredEnv(task, max_steps=max_steps, executor="oracle")  # the teacher may be privileged
    recorder = _RecordingExpert(env, task, episode)
    steps = 0

    def on_step(_i: int, _observation: str, plan: str, result) -> None:
        nonlocal steps
        steps += plan != "End"
        if result.won:
            recorder.act(result.observation, final=True)

    run_lockstep([(recorder, task)], max_steps, envs=[env], on_step=on_step, raise_errors=True)
    return Episode(recorder.rows, env.won, steps, recorder.expert.instance_gotos)


def expert_solves(task: Task, max_steps: int = DEFAULT_MAX_STEPS) -> bool:
    """Whether the expert wins ``task`` within ``max_steps`` with Table A.6 plans only."""
    ep = run_expert_episode(task, max_steps=max_steps)
    return ep.won and ep.instance_gotos == 0


def solvable_tasks(n: int, seed: int, scenes: list[str] | None = None, prefix: str = "procgen",
                   max_steps: int = DEFAULT_MAX_STEPS, sliced_fraction: float = 0.1) -> tuple[list[Task], int]:
    """The first ``n`` procedural tasks the expert solves; returns (tasks, draws left out)."""
    drawn = max(n + n // 20 + 8, 1)
    while True:
        pool = generate_tasks(drawn, seed, scenes=scenes, prefix=prefix, sliced_fraction=sliced_fraction)
        kept = [t for t in pool if expert_solves(t, max_steps)]
        if len(kept) >= n or drawn > 4 * n + 64:
            kept = kept[:n]
            last = pool.index(kept[-1]) + 1 if kept else len(pool)
            return kept, last - len(kept)
        drawn *= 2


def real_tasks(source: str, data_root: str | Path, split: str | None = None) -> list[Task]:
    """Tasks from the real datasets: ``alfworld`` games or ``alfred`` trajectories (rejections skipped).

    ``data_root`` holds ``alfworld/json_2.1.1`` and ``alfred/json_2.1.0`` (the shared data folder); held-out
    scenes are dropped so Unseen Environment stays unseen.
    """
    from deder_training.sim.alfred_traj import load_trajectory
    from deder_training.sim.alfworld_games import TaskRejected, load_game

    root = Path(data_root)
    layouts = {"alfworld": (load_game, "alfworld/json_2.1.1", "valid_train", "game.tw-pddl"),
               "alfred": (load_trajectory, "alfred/json_2.1.0", "train", "traj_data.json")}
    if source not in layouts:
        raise ValueError(f"real_tasks: source must be 'alfworld' or 'alfred', got {source!r}")
    loader, sub, default_split, name = layouts[source]
    files = sorted((root / sub / (split or default_split)).glob(f"*/*/{name}"))
    if not files:
        raise FileNotFoundError(f"no {source} files under {root} (split {split or 'default'})")
    tasks = []
    for f in files:
        try:
            task = loader(f)
        except TaskRejected:
            continue
        if task.scene not in HOLDOUT_SCENES:
            tasks.append(task)
    return tasks


def build_expert_dataset(out_dir: str | Path, n_trajectories: int = 312, seed: int = 0, max_steps: int = DEFAULT_MAX_STEPS,
                         tasks: list[Task] | None = None, sliced_fraction: float = 0.1) -> Path:
    """Write D_exp to ``out_dir``; returns the path of ``expert.jsonl``."""
    if n_trajectories < 1:
        raise ValueError(f"n_trajectories: expected >= 1, got {n_trajectories}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenes = [s for s in default_catalog().scenes if s not in HOLDOUT_SCENES]
    left_out = 0
    if tasks is None:
        tasks, left_out = solvable_tasks(n_trajectories, seed, scenes=scenes, max_steps=max_steps,
                                         sliced_fraction=sliced_fraction)
    jsonl = out / "expert.jsonl"
    steps, types = [], Counter()
    with jsonl.open("w", encoding="utf-8") as fh:
        for i, task in enumerate(tqdm(tasks, desc="D_exp", unit="traj")):
            ep = run_expert_episode(task, episode=i, max_steps=max_steps)
            steps.append(ep.steps)
            types[task.task_type] += 1
            for row in ep.rows:
                fh.write(json.dumps(row) + "\n")
    tasks_sha = write_tasks(out / "tasks.jsonl", tasks)
    manifest = {
        "config": {"n_trajectories": n_trajectories, "max_steps": max_steps,
                   "source": ",".join(sorted({t.source for t in tasks})),
                   "sliced_fraction": sliced_fraction,
                   "holdout_scenes": list(HOLDOUT_SCENES)},
        "seed": seed, "code_version": code_version(), "sha256": sha256_file(jsonl), "tasks_sha256": tasks_sha,
        "trajectories": len(tasks), "transitions": sum(1 for _ in jsonl.open()), "draws_left_out": left_out,
        "mean_expert_steps": sum(steps) / max(len(steps), 1), "task_types": dict(sorted(types.items())),
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return jsonl
