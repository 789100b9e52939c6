"""The observation-only PDDL-rule expert and its D_exp rollouts."""

import json
import statistics
from pathlib import Path

import pytest

from deder_training.data.expert import RuleExpert
from deder_training.data.expert_belief import Belief, split_names
from deder_training.data.expert_dataset import build_expert_dataset, run_expert_episode
from deder_training.sim.alfred_traj import load_trajectory, replay_plan
from deder_training.sim.alfworld_games import TaskRejected, load_game
from deder_training.sim.env import AlfredEnv
from deder_training.sim.procgen import generate_tasks
from deder_training.sim.task import Goal

GAMES = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "alfworld" / "json_2.1.1" / "valid_seen"
needs_games = pytest.mark.skipif(not GAMES.exists(), reason="shared ALFWorld games not present")
ROOM = ("You are in the middle of a room. Looking quickly around you, you see a countertop 2, a countertop 1, "
        "a fridge 1, and a sinkbasin 1.\n\nYour task is to: put a clean apple in fridge.")


def test_belief_reads_engine_sentences():
    b = Belief()
    b.update(ROOM)
    assert b.receptacles == ["countertop 2", "countertop 1", "fridge 1", "sinkbasin 1"]
    b.update("You arrive at loc 5. The fridge 1 is closed.")
    assert b.location == "fridge 1" and b.closed["fridge 1"] and "fridge 1" not in b.visited
    b.update("You open the fridge 1. The fridge 1 is open. In it, you see a apple 1, and a egg 2.")
    assert b.contents["fridge 1"] == {"apple 1", "egg 2"}
    b.update("You pick up the apple 1 from the fridge 1.")
    assert b.holding == "apple 1" and b.where_is("apple 1") == ""
    b.update("You clean the apple 1 using the sinkbasin 1.")
    assert "apple 1" in b.cleaned
    b.update("Nothing happens.")
    assert b.last_failed and b.holding == "apple 1"
    assert split_names("a bed 2, a desk 1, and a sidetable 1.") == ["bed 2", "desk 1", "sidetable 1"]
    assert split_names("nothing") == []


def test_expert_acts_on_what_it_observed():
    expert = RuleExpert(Goal("pick_clean_then_place_in_recep", "Apple", "Fridge"))
    # Unseen apple: the likely receptacle types cheapest to exhaust first (1 sink basin, then 2 countertops).
    assert expert.act(ROOM) == "GotoLocation SinkBasin"
    assert expert.act("You arrive at loc 9. On the sinkbasin 1, you see a mug 1.") == "GotoLocation CounterTop"
    plan = expert.act("You arrive at loc 3. On the countertop 1, you see a apple 1, and a mug 2.")
    assert plan == "PickupObject Apple CounterTop"
    assert expert.act("You pick up the apple 1 from the countertop 1.") == "GotoLocation SinkBasin"
    assert expert.act("You arrive at loc 9. On the sinkbasin 1, you see a mug 1.") == "CleanObject Apple SinkBasin"
    assert expert.act("You clean the apple 1 using the sinkbasin 1.") == "GotoLocation Fridge"
    assert expert.act("You arrive at loc 5. The fridge 1 is closed.") == "OpenObject Fridge"
    opened = "You open the fridge 1. The fridge 1 is open. In it, you see nothing."
    assert expert.act(opened) == "PutObject Apple Fridge"
    assert expert.act("You put the apple 1 in/on the fridge 1.") == "End"
    assert expert.last.subgoal == "put apple in fridge"


def test_expert_solves_generated_tasks():
    tasks = generate_tasks(140, seed=11)
    results = [run_expert_episode(t) for t in tasks]
    won = sum(r.won for r in results)
    # Measured 2097/2100 raw draws (seed 0); the 3 misses are exhaustive searches of 19+ cabinets.
    assert won >= 138, [t.task_id for t, r in zip(tasks, results, strict=True) if not r.won]
    assert statistics.fmean(r.steps for r in results if r.won) < 12


@needs_games
def test_expert_solves_every_solvable_alfworld_game_faster_than_alfworlds_expert():
    steps, alfred_len, equal, alfred_won = [], [], 0, 0
    for game in sorted(GAMES.glob("*/*/game.tw-pddl")):
        try:
            task = load_game(game)
        except TaskRejected:
            continue
        ep = run_expert_episode(task, max_steps=50)
        assert ep.won, f"expert failed {game}"
        steps.append(ep.steps)
        traj = load_trajectory(game.parent / "traj_data.json")
        assert traj.goal.task_type == task.goal.task_type
        assert traj.goal.object_target.lower() == task.goal.object_target.lower()
        plan = [p for p in traj.expert_plan if p != "End"]
        alfred_len.append(len(plan))
        equal += len(plan) == ep.steps
        alfred_won += replay_plan(AlfredEnv(task, max_steps=50), traj.expert_plan)[0]
    print(f"expert: {len(steps)} games won, mean {statistics.fmean(steps):.2f} steps; ALFRED plans mean "
          f"{statistics.fmean(alfred_len):.2f}, equal length {equal}, ALFRED plan reaches the goal {alfred_won}")
    assert len(steps) == 140  # ALFWorld's hand-coded expert: 118/140 in 16.8 steps
    assert statistics.fmean(steps) < 16.8
    assert alfred_won >= 90  # measured 93: ALFRED's type-level plans lack which instance to visit


def test_expert_dataset_rows_follow_the_contract(tmp_path):
    jsonl = build_expert_dataset(tmp_path / "a", n_trajectories=14, seed=5)
    again = build_expert_dataset(tmp_path / "b", n_trajectories=14, seed=5)
    manifest = json.loads((jsonl.parent / "manifest.json").read_text())
    assert manifest["sha256"] == json.loads((again.parent / "manifest.json").read_text())["sha256"]
    assert manifest["trajectories"] == 14 and manifest["seed"] == 5 and manifest["code_version"]
    rows = [json.loads(line) for line in jsonl.read_text().splitlines()]
    assert manifest["transitions"] == len(rows)
    keys = {"task_id", "episode", "step", "task", "task_type", "observation", "plan", "prev_plan", "history", "oracle"}
    oracle_keys = {"goal_text", "location", "holding", "relevant", "subgoal", "remaining", "target_object",
                   "target_receptacle", "action_type"}
    by_episode = {}
    for row in rows:
        assert set(row) == keys and set(row["oracle"]) == oracle_keys
        assert row["oracle"]["action_type"] == row["plan"].split()[0]
        by_episode.setdefault(row["episode"], []).append(row)
    assert len(by_episode) == 14
    for ep in by_episode.values():
        assert [r["step"] for r in ep] == list(range(len(ep)))
        assert ep[0]["prev_plan"] == "" and "Your task is to:" in ep[0]["observation"]
        assert ep[-1]["plan"] == "End"
        for prev, row in zip(ep, ep[1:], strict=False):
            assert row["prev_plan"] == prev["plan"] and row["history"] == prev["history"] + [prev["plan"]]
        assert all(not r["plan"].startswith("go to") for r in ep)  # Table A.6 plans only


def test_belief_tracks_real_engine_transcripts():
    transcripts = GAMES.parents[1] / "transcripts"
    if not transcripts.exists():
        pytest.skip("engine transcripts not present")
    checked = 0
    for name in ("valid_seen.jsonl", "valid_train.jsonl"):
        for line in (transcripts / name).read_text().splitlines():
            game = json.loads(line)
            b = Belief()
            b.update(game["initial_observation"].split("-= Welcome to TextWorld, ALFRED! =-")[-1].strip())
            assert b.receptacles, game["game"]
            for step in game["steps"]:
                b.update(step["observation"])
                words = step["command"].split()
                if words[:2] == ["go", "to"]:
                    assert b.location == " ".join(words[2:]), (step, b.location)
                elif words[0] == "take":
                    assert b.holding == " ".join(words[1:3])
                elif words[0] == "put":
                    assert b.holding == "" and b.where_is(" ".join(words[1:3])) == " ".join(words[-2:])
                checked += 1
    assert checked > 1000
