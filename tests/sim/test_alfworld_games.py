"""The ALFWorld game loader on the real shared data, and replay fidelity against the real engine."""

from __future__ import annotations

import json

import pytest
from sim_helpers import ALFWORLD, DATA, needs_data

from deder_training.sim.alfworld_games import TaskRejected, load_game, load_split
from deder_training.sim.env import AlfredEnv
from deder_training.sim.fidelity import run_fidelity

pytestmark = needs_data()
GAME = ALFWORLD / "json_2.1.1/valid_train/look_at_obj_in_light-Book-None-DeskLamp-302/trial_T20190909_085137_911990/game.tw-pddl"


def test_load_one_game():
    task = load_game(GAME)
    assert task.source == "alfworld" and task.scene == "FloorPlan302"
    assert task.goal.task_type == "look_at_obj_in_light" and task.goal.object_target == "Book"
    assert task.goal.toggle_target == "DeskLamp" and task.description == "look at book under the desklamp."
    assert task.expert_plan[-1] == "End" and task.expert_plan[0].startswith("GotoLocation ")
    assert len(task.annotations) >= 1
    lamps = [o for o in task.objects if o.object_type == "DeskLamp"]
    assert lamps and lamps[0].parent is not None


def test_split_counts_on_shared_data():
    train, train_rejected = load_split(ALFWORLD / "json_2.1.1/valid_train")
    seen, seen_rejected = load_split(ALFWORLD / "json_2.1.1/valid_seen")
    assert (len(train), sum(train_rejected.values())) == (200, 0)
    assert (len(seen), sum(seen_rejected.values())) == (140, 47)
    assert all(r.startswith("the ALFWorld engine marks this game unsolvable") for r in seen_rejected)
    lamp = [n for r, n in seen_rejected.items() if "toggle target FloorLamp is in no receptacle" in r]
    assert lamp == [13]
    everything, none = load_split(ALFWORLD / "json_2.1.1/valid_seen", allow_unsolvable=True)
    assert len(everything) == 187 and not none


def test_bad_game_files_are_rejected(tmp_path):
    with pytest.raises(TaskRejected, match="cannot read"):
        load_game(tmp_path / "missing" / "game.tw-pddl")
    (tmp_path / "game.tw-pddl").write_text(json.dumps({"nope": 1}))
    (tmp_path / "traj_data.json").write_text("{}")
    with pytest.raises(TaskRejected, match="no pddl_problem"):
        load_game(tmp_path / "game.tw-pddl")
    game = json.loads(GAME.read_text())
    traj = json.loads((GAME.parent / "traj_data.json").read_text())
    (tmp_path / "game.tw-pddl").write_text(json.dumps(game))
    (tmp_path / "traj_data.json").write_text(json.dumps({**traj, "task_type": "juggle"}))
    with pytest.raises(TaskRejected, match="task_type 'juggle'"):
        load_game(tmp_path / "game.tw-pddl")
    traj["pddl_params"]["object_target"] = "Unicorn"
    (tmp_path / "traj_data.json").write_text(json.dumps(traj))
    with pytest.raises(TaskRejected, match="'Unicorn' has no instance"):
        load_game(tmp_path / "game.tw-pddl")


def test_expert_plan_of_a_loaded_game_runs_in_the_env():
    task = load_game(GAME)
    env = AlfredEnv(task, executor="oracle")  # ALFRED's plan goes to a desk lamp it has not seen yet
    assert env.reset().startswith("You are in the middle of a room. Looking quickly around you, you see a bed 1,")
    results = [env.step(p) for p in task.expert_plan]
    assert results[-1].won or any(r.won for r in results)


def test_fidelity_every_transcript_step_matches_the_engine():
    report = run_fidelity(DATA)
    assert report.episodes == report.loaded == 340
    assert report.won_same_step == 340
    assert report.initial_exact == 340 and report.admissible_exact == 340
    assert report.steps == 2006 and report.steps_exact == 2006 and report.steps_same_objects == 2006
    assert report.mismatches == []
