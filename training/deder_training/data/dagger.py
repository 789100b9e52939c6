"""On-policy rationale aggregation (DAgger; Ross, Gordon and Bagnell, AISTATS 2011). Our extension, not in
the DeDer paper.

The distilled student only ever sees states the expert visits, so one wrong plan leads it into states it
was never trained on. A round of aggregation rolls the current student (Φ_R, Φ_P) out in the simulator;
at every state it visits, the PDDL-rule expert labels the plan it would issue from the student's own
observation history (it acts from observations alone), and the row gets the KG the student itself
retrieved there. The rationale teacher then writes the rationale set of each labelled row, and the rows
join D_Rtn for the next stretch of training.

Mixing schedule: in round r the executed plan is the expert's with probability β^r (DAgger's β_i =
p^(i-1) with round 0 being D_exp itself, which is all expert), else the student's. Labels the student
cannot learn are left out and counted: instance-level ``go to`` commands (outside Table A.6) and the
expert's ``End`` on a state that is not won (it gives the task up).
"""

from __future__ import annotations

import json
import logging
import random
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deder_msgs_py.serving import DEFAULT_MAX_STEPS
from deder_planner_node.plan_grammar import PLAN_GRAMMAR
from tqdm import tqdm

from deder_training.data.expert import Intent, RuleExpert
from deder_training.data.expert_dataset import _oracle
from deder_training.sim.env import AlfredEnv
from deder_training.sim.lockstep import run_lockstep
from deder_training.sim.task import Task
from deder_training.teachers.teacher_config import TeacherConfig

log = logging.getLogger(__name__)
ROWS_FILE = "dagger.jsonl"
MANIFEST_FILE = "manifest.json"


def mixing_probability(beta: float, round_index: int) -> float:
    """β^r: the chance that round ``round_index`` (1-based) executes the expert's plan instead."""
    if round_index < 1:
        raise ValueError(f"aggregation rounds are numbered from 1, got {round_index}")
    return float(beta) ** round_index


def is_table_plan(plan: str) -> bool:
    """Whether ``plan`` is a Table A.6 plan with the right number of arguments."""
    words = str(plan).split()
    return bool(words) and words[0] in PLAN_GRAMMAR and len(words) - 1 == len(PLAN_GRAMMAR[words[0]])


class LabellingEpisode:
    """One rollout of the student with the expert alongside: records a labelled row per visited state.

    ``student`` is a ``DederPolicy`` (anything with ``reset``, ``last_plan`` and ``last_step.subgraph``);
    the expert is told which plan was really executed, so its belief follows the student's trajectory.
    """

    def __init__(self, student: Any, env: AlfredEnv, task: Task, episode: int, round_index: int, beta: float,
                 seed: int) -> None:  # fmt: skip
        self.student, self.env, self.task = student, env, task
        self.episode, self.round = episode, round_index
        self.expert = RuleExpert(task.goal)
        self.rng = random.Random(f"dagger:{seed}:{round_index}:{task.task_id}")
        self.beta = mixing_probability(beta, round_index)
        self.history: list[str] = []
        self.rows: list[dict[str, Any]] = []
        self.left_out: Counter[str] = Counter()

    def reset(self, task_description: str) -> None:
        self.student.reset(task_description)

    @property
    def held_goal(self):
        """The student's goal (the agent executor grounds with it; lockstep.held_goal)."""
        return getattr(self.student, "held_goal", None)

    def act(self, observation: str) -> str:
        """Unbatched: the student's plan, then ``choose``."""
        return self.choose(observation, self.student.act(observation))

    def choose(self, observation: str, student_plan: str) -> str:
        """Label the state with the expert's plan, record the row, return the plan to execute."""
        label = self.expert.act(observation)
        intent = self.expert.last
        row = {
            "task_id": self.task.task_id, "episode": self.episode, "step": len(self.history),
            "task": self.task.description, "task_type": self.task.task_type, "observation": observation,
            "plan": label, "prev_plan": self.history[-1] if self.history else "", "history": list(self.history),
            "oracle": _oracle(self.env, self.expert, self.task), "subgraph": self.student.last_step.subgraph,
            "round": self.round, "student_plan": student_plan,
        }  # fmt: skip
        if label.startswith("go to"):
            self.left_out["instance goto"] += 1
        elif label == "End":
            self.left_out["expert gives up"] += 1
        else:
            self.rows.append(row)
        # Only a label the student could learn is executed: an expert's End here would give the task up.
        expert_turn = self.rng.random() < self.beta and is_table_plan(label) and label != "End"
        executed = label if expert_turn else student_plan
        if executed != label:
            # The expert's belief must follow what was really done: its previous plan is the student's
            # (a malformed one changes nothing), a goto it expected no longer applies, and the student's
            # failures are not its own (three of its own in a row make it give up).
            self.expert.last = Intent(executed if is_table_plan(executed) else "", intent.subgoal, intent.remaining)
            self.expert._expected = ""
            self.expert._failures = 0
        self.student.last_plan = executed  # a_{t-1} of the student's next KG update
        self.history.append(executed)
        return executed


def _batched(student_act_batch):
    """The lockstep step of labelling episodes whose students share ``student_act_batch`` (one batched
    model call for all of them, as evaluation does); None: each student acts on its own."""
    def act_batch(episodes: Sequence[LabellingEpisode], observations: Sequence[str]) -> list[str]:
        students = [e.student for e in episodes]
        plans = (student_act_batch(students, observations) if student_act_batch is not None
                 else [s.act(o) for s, o in zip(students, observations, strict=True)])
        return [e.choose(o, p) for e, o, p in zip(episodes, observations, plans, strict=True)]
    return act_batch


@dataclass
class RolloutSummary:
    """What one aggregation round collected."""

    episodes: int
    won: int
    rows: int
    left_out: dict[str, int]

    @property
    def success_rate(self) -> float:
        return 100.0 * self.won / max(1, self.episodes)


def collect_round(student_factory, tasks: Sequence[Task], round_index: int, beta: float = 0.5, seed: int = 0,
                  max_steps: int = DEFAULT_MAX_STEPS, episode_offset: int = 0, batch_size: int = 64,
                  progress: bool = True, executor: str = "agent") -> tuple[list[dict[str, Any]], RolloutSummary]:  # fmt: skip
    """Roll ``student_factory(task, seed)`` out on ``tasks``; the labelled rows (D_exp schema + subgraph,
    round, student_plan) in task order, and a summary. Episode ids start at ``episode_offset``; ``executor``
    grounds the executed plans (the one the policy is scored with)."""
    rows: list[dict[str, Any]] = []
    left_out: Counter[str] = Counter()
    won = 0
    act_batch = _batched(getattr(student_factory, "act_batch", None))
    with tqdm(total=len(tasks), desc=f"aggregation round {round_index}", unit="ep", disable=not progress) as bar:
        for start in range(0, len(tasks), batch_size):
            chunk = list(enumerate(tasks[start:start + batch_size], start))
            envs = [AlfredEnv(task, max_steps=max_steps, executor=executor) for _, task in chunk]
            episodes = [LabellingEpisode(student_factory(task, seed), env, task, episode_offset + i, round_index,
                                         beta, seed) for (i, task), env in zip(chunk, envs, strict=True)]
            run_lockstep([(e, e.task) for e in episodes], max_steps, act_batch, envs=envs)
            for e, env in zip(episodes, envs, strict=True):
                rows.extend(e.rows)
                left_out.update(e.left_out)
                won += int(env.won)
            bar.update(len(chunk))
    return rows, RolloutSummary(len(tasks), won, len(rows), dict(left_out))


def write_round(out_dir: Path, rows: Sequence[dict[str, Any]], summary: RolloutSummary, config: dict) -> Path:
    """``out_dir/dagger.jsonl`` (the rows) and ``manifest.json`` (config, counts, student SR)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / ROWS_FILE
    with open(path, "w", encoding="utf-8") as f:
        for row in rows:
            f.write(json.dumps(row, sort_keys=True) + "\n")
    manifest = {"config": config, "episodes": summary.episodes, "student_won": summary.won,
                "student_sr": round(summary.success_rate, 2), "rows": summary.rows, "left_out": summary.left_out}
    (out_dir / MANIFEST_FILE).write_text(json.dumps(manifest, indent=2) + "\n")
    return path


def dedupe(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Drop a row whose (episode, KG, label) an earlier row of the episode already has: a student stuck
    in a loop revisits the same state, and one labelled copy of it is enough."""
    seen, out = set(), []
    for row in rows:
        key = (row["episode"], row["subgraph"], row["plan"])
        if key not in seen:
            seen.add(key)
            out.append(row)
    return out


def round_tasks(tasks_jsonl: Path, fresh: int, seed: int, round_index: int) -> list[Task]:
    """D_exp's own tasks plus ``fresh`` new expert-solvable procedural tasks drawn for this round (never
    from the Unseen Environment scenes)."""
    from deder_training.data.expert_dataset import HOLDOUT_SCENES, solvable_tasks
    from deder_training.data.task_io import read_tasks
    from deder_training.sim.scenes import default_catalog

    tasks = read_tasks(tasks_jsonl)
    if fresh > 0:
        scenes = [s for s in default_catalog().scenes if s not in HOLDOUT_SCENES]
        extra, _ = solvable_tasks(fresh, seed=10_007 * (seed + 1) + round_index, scenes=scenes,
                                  prefix=f"dagger{round_index}")
        tasks += extra
    return tasks


def build_round(out_dir: Path, student_factory, tasks: Sequence[Task], round_index: int, beta: float = 0.5,
                seed: int = 0, max_steps: int = DEFAULT_MAX_STEPS, teacher: str | dict | TeacherConfig = "oracle",
                progress: bool = True, executor: str = "agent") -> Path:
    """One aggregation round on disk: ``dagger.jsonl`` (labelled rows), ``rationales/`` (the teacher's
    D_Rtn build over them) and ``records.jsonl`` (accepted rows with rationales and the student's KG,
    ready for distillation). Episode ids are offset by 1,000,000 per round so they never collide with
    D_exp's or another round's in L_Con's step neighbours."""
    from deder_training.rationales.build import build_rationale_dataset

    rows, summary = collect_round(student_factory, tasks, round_index, beta=beta, seed=seed, max_steps=max_steps,
                                  episode_offset=1_000_000 * round_index, progress=progress, executor=executor)
    kept = dedupe(rows)
    summary.left_out["duplicate state"] = len(rows) - len(kept)
    summary.rows = len(kept)
    teacher = TeacherConfig(kind=teacher) if isinstance(teacher, str) else TeacherConfig.from_dict(teacher) \
        if isinstance(teacher, dict) else teacher
    config = {"round": round_index, "beta": beta, "mixing_probability": mixing_probability(beta, round_index),
              "seed": seed, "max_steps": max_steps, "teacher": teacher.public(), "tasks": len(tasks),
              **({"executor": executor} if executor != "agent" else {})}
    labelled = write_round(out_dir, kept, summary, config)
    rationales = build_rationale_dataset(labelled, out_dir / "rationales", teacher_config=teacher, progress=progress)
    subgraphs = {(r["episode"], r["step"]): r["subgraph"] for r in kept}
    records = out_dir / "records.jsonl"
    with open(rationales) as src, open(records, "w", encoding="utf-8") as dst:
        for line in src:
            if line.strip():
                row = json.loads(line)
                row["subgraph"] = subgraphs[(row["episode"], row["step"])]
                dst.write(json.dumps(row, sort_keys=True) + "\n")
    log.info("round %d: student SR %.1f on %d tasks, %d rows (%s left out)", round_index, summary.success_rate,
             summary.episodes, summary.rows, summary.left_out)
    return records
