"""On-policy aggregation (deder_training.data.dagger): rows come from the states the student visits, labelled by
the expert from the student's own observation history; the pipeline's rounds train on them."""

import json
import re
from dataclasses import replace

import pytest
import torch
from deder_kg_node.graph import KGConfig

from deder_training.data.dagger import collect_round, dedupe, is_table_plan, mixing_probability
from deder_training.data.expert_dataset import run_expert_episode, solvable_tasks
from deder_training.pipeline import PipelineConfig, run_pipeline
from deder_training.pipeline_config import AggregationConfig, DataConfig, EvalConfig, default_train


class ScriptedStudent:
    """Plays a fixed list of plans (then ``End``); stands in for Φ_R/Φ_P in the labeller's unit tests."""

    def __init__(self, plans):
        self.plans, self.last_plan, self.seen = list(plans), None, []
        self.last_step = type("Step", (), {"subgraph": ""})()

    def reset(self, task):
        self.seen, self.last_plan = [], None

    def act(self, observation):
        self.seen.append((observation, self.last_plan))
        self.last_step.subgraph = f"step {len(self.seen)}: {observation[:40]}"
        return self.plans[len(self.seen) - 1] if len(self.seen) <= len(self.plans) else "End"


@pytest.fixture(scope="module")
def task():
    tasks, _ = solvable_tasks(4, seed=3)
    return next(t for t in tasks if run_expert_episode(t).steps >= 4)


def test_mixing_schedule_and_plan_check():
    assert [mixing_probability(0.5, r) for r in (1, 2, 3)] == [0.5, 0.25, 0.125]
    with pytest.raises(ValueError):
        mixing_probability(0.5, 0)
    assert is_table_plan("PutObject Apple Fridge") and is_table_plan("End")
    assert not is_table_plan("PutObject Apple") and not is_table_plan("go to fridge 1") and not is_table_plan("")


def test_beta_one_reproduces_the_experts_own_trajectory(task):
    """Executing every label is the expert's own rollout: the same states and plans as D_exp (minus End)."""
    own = run_expert_episode(task)
    rows, summary = collect_round(lambda t, s: ScriptedStudent([]), [task], 1, beta=1.0, progress=False)
    assert summary.won == 1
    assert [(r["observation"], r["plan"]) for r in rows] == [(r["observation"], r["plan"]) for r in own.rows[:-1]]


def test_rows_come_from_the_states_the_student_visits(task):
    """β = 0: the student's detour is executed; its states are labelled, and the expert follows them."""
    own = run_expert_episode(task)
    expert_first = own.rows[0]["plan"]
    room = own.rows[0]["observation"]
    # A detour: the first receptacle type of the room that the expert does not go to first.
    listed = re.findall(r"an? (\w+) \d+", room.split("you see", 1)[1].split("\n")[0])
    from deder_training.data.expert import RuleExpert

    camel = RuleExpert(task.goal).camel
    detour = next(f"GotoLocation {camel(t)}" for t in listed if f"GotoLocation {camel(t)}" != expert_first)
    plans = [detour, detour, "OpenObject Nothing"]
    students = []

    def factory(t, seed):
        students.append(ScriptedStudent(plans))
        return students[-1]

    rows, summary = collect_round(factory, [task], 1, beta=0.0, progress=False)
    assert summary.won == 0 and len(rows) >= 3
    assert rows[0]["plan"] == expert_first and rows[0]["student_plan"] == detour
    # Each row's state is the one the student's plans led to, and its history is the student's.
    assert [r["observation"] for r in rows] == [o for o, _ in students[0].seen][: len(rows)]
    assert rows[1]["history"] == [detour] and rows[1]["prev_plan"] == detour
    assert rows[1]["oracle"]["location"] == detour.split()[1]
    assert rows[1]["observation"] not in {r["observation"] for r in own.rows}
    # The expert saw the detour's receptacle: it does not send the student back to where it stands.
    assert rows[1]["plan"] != detour
    assert all(is_table_plan(r["plan"]) and r["plan"] != "End" for r in rows)
    assert [r["subgraph"].split(":")[0] for r in rows] == [f"step {i + 1}" for i in range(len(rows))]  # its own KG
    assert all(r["round"] == 1 for r in rows)


def test_dedupe_keeps_one_row_per_repeated_state():
    rows = [{"episode": 1, "subgraph": "g", "plan": "End"}, {"episode": 1, "subgraph": "g", "plan": "End"},
            {"episode": 2, "subgraph": "g", "plan": "End"}, {"episode": 1, "subgraph": "h", "plan": "End"}]
    assert dedupe(rows) == [rows[0], rows[2], rows[3]]


@pytest.mark.slow
def test_pipeline_aggregation_round_trains_on_student_states(tmp_path):
    torch.set_num_threads(1)
    config = PipelineConfig(
        out=str(tmp_path / "run"), data=DataConfig(n_trajectories=6), max_steps=6,
        eval=EvalConfig(category_sizes={"train": 3, "seen": 3, "unseen_spatial": 3, "unseen_environment": 2}),
        train=replace(default_train(), reasoner_steps=2, planner_steps=2, batch_size=2, copy_pretrain_steps=2),
        kg=KGConfig(encoder="lexical"), threads=1,
        dagger=AggregationConfig(rounds=1, reasoner_steps=2, planner_steps=2, fresh_tasks=2),
    )
    logs: list[str] = []
    run_pipeline(config, log=logs.append)
    seed_dir = tmp_path / "run" / "seed0"
    agg = seed_dir / "round1" / "aggregate"
    manifest = json.loads((agg / "manifest.json").read_text())
    assert manifest["episodes"] == 6 + 2 and manifest["config"]["mixing_probability"] == 0.5
    records = [json.loads(line) for line in (agg / "records.jsonl").read_text().splitlines()]
    assert records and all(r["round"] == 1 and len(r["rationales"]) == 7 and r["subgraph"] for r in records)
    assert any(r["student_plan"] != r["plan"] for r in records)  # states the expert alone would not label
    # The round continued from round 0's Φ_R on D_Rtn + the round's rows, and the policy is round 1's.
    hashes = json.loads((seed_dir / "round1" / "reasoner" / "final" / "data_hashes.json").read_text())
    d_rtn = len((tmp_path / "run" / "kg" / "records.jsonl").read_text().splitlines())
    assert int(hashes["n_records"]) == d_rtn + len(records)
    assert (seed_dir / "policy" / "reasoner").resolve() == (seed_dir / "round1" / "reasoner" / "final").resolve()
    assert sum("running" in line for line in logs) == 4 + 2 + 3 + 1
    rerun: list[str] = []
    run_pipeline(config, log=rerun.append)
    assert not any("running" in line for line in rerun)
