"""The rule registry (deder_msgs_py.rule_registry): every agent-side rule named once, with a switch that
reaches the in-process policy, the nodes and the CLI; ``--rules none`` leaves the model's own decoding
untouched; ``rules-only`` (no model) is seeded and reproducible; results.json records the rule set."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest
from deder_msgs_py.rule_registry import GOAL_RULES, RULE_NAMES, RULES, parse_rules, rules_text
from deder_msgs_py.serving import SWITCHES, Serving
from deder_ros_common.serving_params import NODE_KEYS, effective, node_rules
from deder_task.goal_affordance import goal_afford
from deder_task.goal_templates import GOAL

HERE = Path(__file__).resolve().parent


def test_every_rule_is_one_switch_of_the_serving_contract_and_of_its_node() -> None:
    for rule in RULES:
        assert rule.purpose and rule.developed_on, rule.name
        assert rule.name in SWITCHES and isinstance(getattr(Serving(), rule.name), bool)
        assert rule.name in NODE_KEYS[rule.node], (rule.name, rule.node)
        assert set(rule.needs) <= set(RULE_NAMES)
    assert sorted(node_rules("planner_node") + node_rules("kg_node")) == sorted(RULE_NAMES)


def test_rules_specs() -> None:
    assert parse_rules("all") == dict.fromkeys(RULE_NAMES, True)
    assert parse_rules("none") == dict.fromkeys(RULE_NAMES, False)
    picked = parse_rules("afford, guard")
    assert [k for k, on in picked.items() if on] == ["afford", "guard"]
    assert rules_text(picked) == "afford,guard" and rules_text(parse_rules("all")) == "all"
    for bad in ("", "afford,psychic", "everything"):
        with pytest.raises(ValueError, match="expected all, none or a comma-separated list"):
            parse_rules(bad)
    served = Serving().with_rules("none")
    assert not any(served.rules().values()) and served.constrained  # the grammar is decoding, not a rule
    assert "rules none" in served.describe() and served.goal_rules() == frozenset()


def test_a_nodes_rules_parameter_sets_its_switches() -> None:
    params = {"afford": True, "goal_filter": True, "guard": False, "rules": "guard"}
    applied = effective("planner_node", {**dict.fromkeys(NODE_KEYS["planner_node"], True), **params})
    assert applied["guard"] and not applied["afford"] and not applied["goal_filter"]
    assert effective("planner_node", {"afford": True, "rules": ""})["afford"]


def test_each_goal_rule_changes_what_the_goal_affordance_leaves() -> None:
    """One state where each goal rule cuts the afforded plans, and with none of them nothing is cut."""
    afford = ["End", "PickupObject Apple CounterTop", "PickupObject Mug CounterTop", "GotoLocation Fridge"]
    rationales = [""] * 7
    rationales[GOAL] = "put a apple in fridge"
    achieved = {"near apple", "at countertop"}
    assert goal_afford(afford, rationales, achieved, "put a apple in fridge", frozenset()) == afford
    every = goal_afford(afford, rationales, achieved, "put a apple in fridge", frozenset(GOAL_RULES))
    assert every == ["PickupObject Apple CounterTop"]  # the pinned pickup of the goal's object lying here
    filtered = goal_afford(afford, rationales, achieved, "put a apple in fridge", frozenset({"goal_filter"}))
    assert "PickupObject Mug CounterTop" not in filtered and "End" in filtered and len(filtered) == 3
    ended = goal_afford(afford, rationales, achieved, "put a apple in fridge", frozenset({"end_check"}))
    assert "End" not in ended and "PickupObject Mug CounterTop" in ended


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    sys.path.insert(0, str(HERE / "ros"))
    from ros_harness import build_tiny_checkpoint

    return build_tiny_checkpoint(tmp_path_factory.mktemp("rules") / "policy", seed=3)


@pytest.mark.parametrize("constrained", [True, False])
def test_rules_none_leaves_the_models_own_decoding_untouched(tiny: Path, constrained: bool) -> None:
    """With --rules none every plan is Φ_P's beam argmax over Φ_R's rationales (the grammar over the KG's
    objects when constrained, free otherwise): nothing avoided, nothing afforded, no goal rule."""
    from deder_training.evaluation.policy_dir import load_policy
    from deder_training.sim.env import AlfredEnv
    from deder_training.sim.procgen import generate_tasks

    overrides = {**parse_rules("none"), "constrained": constrained}
    policy = load_policy(tiny, **overrides)
    planner = policy.planner
    checked = 0
    for task in generate_tasks(3, seed=4):
        env = AlfredEnv(task, max_steps=6)
        observation = env.reset()
        policy.reset(task.description)
        for _ in range(6):
            plan = policy.act(observation)
            assert (policy.last_entities is not None) == constrained
            own = planner.generate(list(policy.last_step.rationales), policy.last_entities, [], afford=None,
                                   avoid_futile_repeat=False)
            assert plan == own
            checked += 1
            result = env.step(plan)
            observation = result.observation
            if result.done:
                break
    assert checked >= 3


def test_rules_only_is_seeded_and_reproducible() -> None:
    from deder_training.evaluation.harness import evaluate, make_policy_factory
    from deder_training.sim.procgen import generate_tasks

    tasks = generate_tasks(6, seed=9)
    play = lambda seed, **o: [e.plans for e in evaluate(make_policy_factory("rules-only", o or None), tasks,  # noqa: E731
                                                         seeds=[seed], max_steps=15).episodes]
    assert play(0) == play(0)
    assert play(0) != play(1)  # the seed reaches the choice
    assert play(0, **parse_rules("afford")) != play(0)  # the rule set reaches the choice


def test_results_record_the_rule_set(tmp_path: Path) -> None:
    from deder_training.data.categories import build_and_save
    from deder_training.data.expert_dataset import build_expert_dataset

    jsonl = build_expert_dataset(tmp_path / "expert", n_trajectories=4, seed=2)
    cats = build_and_save(tmp_path / "categories", jsonl, sizes={"train": 2, "seen": 2, "unseen_spatial": 2,
                                                                  "unseen_environment": 2}, seed=2)
    cmd = [sys.executable, "-m", "deder_training.cli", "eval", "--policy", "rules-only", "--categories", str(cats),
           "--category", "train", "--seeds", "0", "--out", str(tmp_path / "e")]
    out = subprocess.run([*cmd, "--rules", "afford,end_check", "--guard", "on"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert "rules-only (no model): grammar, the checkpoint's beams, rules afford,end_check,guard" in out.stdout
    config = json.loads((tmp_path / "e" / "results.json").read_text())["config"]
    assert [k for k in RULE_NAMES if config["serving"][k]] == ["afford", "end_check", "guard"]
    assert config["executor"] == "agent"
    bad = subprocess.run([*cmd, "--rules", "afford,psychic"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "unknown: psychic" in bad.stderr and "Traceback" not in bad.stderr


def test_the_pipeline_serves_its_rules() -> None:
    from deder_training.pipeline_config import PipelineConfig

    config = PipelineConfig()
    assert config.serving().rules() == parse_rules("all")
    none = dataclasses.replace(config, eval=dataclasses.replace(config.eval, rules="none")).serving()
    assert not any(none.rules().values())
    with pytest.raises(ValueError, match="unknown: psychic"):
        dataclasses.replace(config.eval, rules="psychic")
