"""The learned goal reader through ROS (issue 41): kg_node, a process of the three-node stack serving a policy
folder whose serving.json names a reader, reads a human instruction at the episode's start and settles its
doubtful slot on the room exactly as the in-process DederPolicy does; what it decided is on /diagnostics."""

from __future__ import annotations

import json
import random
import shutil
from dataclasses import replace
from pathlib import Path

import pytest

from deder_training.evaluation.policy_dir import load_policy
from deder_training.ros.bringup import Bringup, stack_overrides
from deder_training.ros.graph_client import StackClient, ros_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]
HUMAN = "heat the egg then leave it on the counter"
OBSERVATIONS = [f"You are in the middle of a room. Looking quickly around you, you see a fridge 1, a microwave 1, "
                f"and a sinkbasin 1.\n\nYour task is to: {HUMAN}",
                "You arrive at loc 3. The fridge 1 is closed.",
                "You open the fridge 1. The fridge 1 is open. In it, you see a egg 1."]


def _reader():
    from deder_kg_node.embeddings import LexicalEncoder
    from deder_kg_node.goal_reader import SLOTS

    from deder_training.goals.goal_rows import GoalRow
    from deder_training.goals.goal_training import HeadConfig, embed, train_heads

    heat = {"kind": "pick_heat_then_place_in_recep", "object": "Egg", "receptacle": "CounterTop", "mrecep": "",
            "lamp": "", "sliced": False}
    cool = {**heat, "kind": "pick_cool_then_place_in_recep", "receptacle": "Fridge"}
    texts = [(text, heat) for text in ("warm up an egg and set it on the counter", HUMAN)]
    texts += [("chill an egg and keep it in the fridge", cool), ("cool the egg, put it in the fridge", cool)]
    rows = [GoalRow(f"t{i}/trial/0", f"trial{i}", text, {s: slots[s] for s in SLOTS}) for i, (text, slots) in enumerate(texts)]
    encoder = LexicalEncoder()
    reader, _ = train_heads(embed(encoder, [r.text for r in rows], progress=False), rows,
                            HeadConfig(epochs=60, weight_decay=0.0), "lexical", encoder, progress=False)
    reader.doubt_threshold = 1.0  # settle whenever the room lacks the value read and has an alternative
    return reader


@pytest.fixture(scope="module")
def policy_dir(tiny_checkpoint: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from deder_msgs_py.serving import read_serving, write_serving

    root = tmp_path_factory.mktemp("reader_policy") / "policy"
    shutil.copytree(tiny_checkpoint, root)
    _reader().save(root / "goal_reader")
    write_serving(root, replace(read_serving(root), goal_reader="goal_reader"))
    return root


def test_kg_node_reads_and_settles_the_goal_as_the_in_process_policy(policy_dir: Path, tmp_path: Path) -> None:
    import torch

    from deder_training.ros.sim_node import RosPolicy

    torch.set_num_threads(1)
    domain = random.randint(101, 232)
    local = load_policy(policy_dir)
    assert local.goal_reader is not None
    local.reset(HUMAN)
    read = local.task
    assert read == "put a hot egg in countertop"  # what the reader read, before the room is seen
    local_plans, local_goals = [], []
    for obs in OBSERVATIONS:
        local_plans.append(local.act(obs))
        local_goals.append(local.task)
    assert local_goals[0] == "put a hot egg in fridge"  # the room lists no countertop: settled on the fridge
    up = Bringup(overrides=stack_overrides(policy_dir), env=ros_env(domain), log_dir=tmp_path)
    up.start()
    client = StackClient("reader_client", domain_id=domain)
    try:
        client.wait_for_stack(90.0)
        ros = RosPolicy(client, step_timeout_s=60.0)
        ros.reset(HUMAN)
        ros_plans, ros_goals = [], []
        for obs in OBSERVATIONS:
            ros_plans.append(ros.act(obs))
            ros_goals.append(ros.held_goal)
        assert ros_plans == local_plans and ros_goals == local_goals
        client.wait_diagnostics(lambda d: '"settled": [{' in d.get("kg_node", {}).get("goal_reading", ""), 10.0)
        decided = json.loads(client.diagnostics["kg_node"]["goal_reading"])
        assert decided["goal"] == local_goals[-1] and decided["settled"][0]["read"] == "CounterTop"
        assert decided["settled"][0]["value"] == "Fridge"
    finally:
        client.close()
        codes = up.stop()
    assert all(code == 0 for code in codes.values()), codes
