"""ALFRED traj_data.json -> Task: every real trajectory loads or is rejected with a stated reason."""

import json
from collections import Counter
from pathlib import Path

import pytest

from deder_training.sim.alfred_traj import load_trajectory, map_high_pddl
from deder_training.sim.alfworld_games import TaskRejected

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "alfred" / "json_2.1.0"
needs_data = pytest.mark.skipif(not DATA.exists(), reason="shared ALFRED data not present")


def test_high_pddl_maps_to_table_a6_grammar():
    high = [
        {"discrete_action": {"action": "GotoLocation", "args": ["countertop"]}, "planner_action": {}},
        {"discrete_action": {"action": "PickupObject", "args": ["apple"]},
         "planner_action": {"objectId": "Apple|+00.00|+00.98|+00.51",
                            "coordinateReceptacleObjectId": ["CounterTop", []]}},
        {"discrete_action": {"action": "GotoLocation", "args": ["microwave"]}, "planner_action": {}},
        {"discrete_action": {"action": "HeatObject", "args": ["apple"]}, "planner_action": {}},
        {"discrete_action": {"action": "GotoLocation", "args": ["sinkbasin"]}, "planner_action": {}},
        {"discrete_action": {"action": "CleanObject", "args": ["apple"]}, "planner_action": {}},
        {"discrete_action": {"action": "PutObject", "args": ["apple", "sinkbasin"]}, "planner_action": {}},
        {"discrete_action": {"action": "NoOp", "args": []}, "planner_action": {}},
    ]
    assert map_high_pddl(high) == (
        "GotoLocation CounterTop", "PickupObject Apple CounterTop", "GotoLocation Microwave",
        "HeatObject Apple Microwave", "GotoLocation SinkBasin", "CleanObject Apple SinkBasin",
        "PutObject Apple SinkBasin", "End")


def test_goto_to_an_object_becomes_its_receptacle():
    high = [{"discrete_action": {"action": "GotoLocation", "args": ["desklamp"]}, "planner_action": {}},
            {"discrete_action": {"action": "ToggleObject", "args": ["desklamp"]},
             "planner_action": {"objectId": "DeskLamp|-01.31|+01.23|-00.99"}}]
    assert map_high_pddl(high, {"DeskLamp|-01.31|+01.23|-00.99": "Desk"})[0] == "GotoLocation Desk"
    with pytest.raises(TaskRejected, match="no receptacle known"):
        map_high_pddl(high, {})


def test_unknown_action_and_bad_file_are_rejected(tmp_path):
    with pytest.raises(TaskRejected, match="unknown high-level action"):
        map_high_pddl([{"discrete_action": {"action": "Teleport", "args": []}, "planner_action": {}}])
    bad = tmp_path / "traj_data.json"
    bad.write_text("{not json")
    with pytest.raises(TaskRejected, match="cannot read JSON"):
        load_trajectory(bad)
    bad.write_text(json.dumps({"task_type": "pick_three", "pddl_params": {}, "scene": {}, "plan": {}}))
    with pytest.raises(TaskRejected, match="not one of the 7"):
        load_trajectory(bad)


@needs_data
def test_one_real_trajectory():
    path = sorted((DATA / "valid_seen").glob("pick_heat_then_place_in_recep-*/*/traj_data.json"))[0]
    task = load_trajectory(path)
    raw = json.loads(path.read_text())
    assert task.scene == f"FloorPlan{raw['scene']['scene_num']}"
    assert task.goal.object_target.lower() == raw["pddl_params"]["object_target"].lower()
    assert task.annotations == tuple(a["task_desc"].strip() for a in raw["turk_annotations"]["anns"])
    assert task.expert_plan[-1] == "End" and any(p.startswith("HeatObject") for p in task.expert_plan)
    assert task.description.startswith(("put a hot", "heat some"))
    placed = [o for o in task.objects if not o.is_receptacle]
    assert placed and all(o.parent in {r.object_id for r in task.objects if r.is_receptacle} for o in placed)


@needs_data
def test_every_trajectory_loads_or_is_rejected_with_a_reason():
    counts = {}
    for split in ("train", "valid_seen"):
        ok, reasons = 0, Counter()
        files = sorted((DATA / split).glob("*/*/traj_data.json"))
        for f in files:
            try:
                load_trajectory(f)
                ok += 1
            except TaskRejected as exc:
                assert str(exc), f"{f}: rejected without a reason"
                reasons[str(exc).split(": ", 1)[-1]] += 1
        counts[split] = (ok, len(files), reasons)
    print({k: (ok, n, dict(r)) for k, (ok, n, r) in counts.items()})
    # Measured: train 6524/6574, valid_seen 249/251 load; the rest name what the plan lacks.
    assert counts["train"][1] == 6574 and counts["train"][0] >= 6500
    assert counts["valid_seen"][1] == 251 and counts["valid_seen"][0] >= 245


@needs_data
def test_reconstructed_placement_against_alfworld_ground_truth():
    import re

    games = DATA.parents[1] / "alfworld" / "json_2.1.1" / "valid_seen"
    if not games.exists():
        pytest.skip("ALFWorld games not present")
    agree = total = 0
    for game in sorted(games.glob("*/*/game.tw-pddl"))[:60]:
        try:
            task = load_trajectory(game.parent / "traj_data.json")
        except TaskRejected:
            continue
        problem = json.loads(game.read_text())["pddl_problem"]
        truth = {a.lower(): b.lower() for a, b in re.findall(r"\(inReceptacle (\S+) (\S+)\)", problem)}
        for o in task.objects:
            if not o.is_receptacle and o.object_id.lower() in truth:
                total += 1
                agree += truth[o.object_id.lower()] == o.parent.lower()
    # Measured 70.2% over all valid_seen trials (3640/5188): the layouts lack some receptacles.
    assert total > 500 and agree / total > 0.6, (agree, total)
