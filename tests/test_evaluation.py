"""The SR/GC harness: expert 100 everywhere, random near 0, results on disk, bad policies contained."""

import json
import subprocess
import sys

import pytest

from deder_training.data.categories import build_and_save, load_categories
from deder_training.data.expert_dataset import build_expert_dataset
from deder_training.evaluation.episodes import run_episode
from deder_training.evaluation.harness import (
    evaluate,
    evaluate_categories,
    make_policy_factory,
    register_policy,
)
from deder_training.evaluation.policies import ExpertPolicy, Policy, RandomPolicy

SIZES = {"train": 14, "seen": 14, "unseen_spatial": 14, "unseen_environment": 7}


@pytest.fixture(scope="module")
def cats(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    jsonl = build_expert_dataset(root / "expert", n_trajectories=14, seed=1)
    return load_categories(build_and_save(root / "categories", jsonl, sizes=SIZES, seed=1)), root


def test_expert_sr_100_and_random_near_0_in_every_category(cats, tmp_path):
    categories, _ = cats
    expert = evaluate_categories(make_policy_factory("expert"), categories, tmp_path / "expert", seeds=[0, 1])
    for name, res in expert["results"].items():
        assert res["sr_mean"] == 100.0 and res["gc_mean"] == 100.0 and res["sr_std"] == 0.0, name
    rand = evaluate_categories(make_policy_factory("random"), categories, tmp_path / "random", seeds=[0, 1, 2])
    for name, res in rand["results"].items():
        assert res["sr_mean"] <= 15.0, (name, res["sr_mean"])
    report = json.loads((tmp_path / "random" / "results.json").read_text())
    assert report["config"]["seeds"] == [0, 1, 2] and set(report["data_sha256"]) == set(SIZES)
    assert set(report["results"]["train"]["per_type"]) <= {t.task_type for t in categories["train"]}
    png = (tmp_path / "random" / "sr_gc.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    # episodes.jsonl: every episode once, with the plans it issued (the expert's all end in a win).
    lines = [json.loads(x) for x in (tmp_path / "expert" / "episodes.jsonl").read_text().splitlines()]
    assert len(lines) == 2 * sum(len(tasks) for tasks in categories.values())
    assert {x["category"] for x in lines} == set(categories)
    assert all(x["won"] and len(x["plans"]) == x["steps"] > 0 for x in lines)


def test_mean_std_over_seeds_and_per_type(cats):
    categories, _ = cats
    tasks = categories["train"][:4]
    res = evaluate(make_policy_factory("random"), tasks, seeds=[0, 1], max_steps=5)
    assert len(res.episodes) == 8 and res.seeds == [0, 1] and res.n_tasks == 4
    per_seed = [100 * sum(e.won for e in res.episodes if e.seed == s) / 4 for s in (0, 1)]
    assert res.sr_mean == pytest.approx(sum(per_seed) / 2)
    assert all(e.steps <= 5 for e in res.episodes)
    assert sum(v["n_tasks"] for v in res.per_type.values()) == 4


def test_policies_follow_the_protocol_and_bad_policies_are_contained(cats):
    categories, _ = cats
    task = categories["train"][0]
    assert isinstance(ExpertPolicy(task.goal), Policy) and isinstance(RandomPolicy(0), Policy)

    class Broken:
        def reset(self, task_description):
            pass

        def act(self, observation):
            raise RuntimeError("boom")

    ep = run_episode(Broken(), task, seed=0, max_steps=3)
    assert not ep.won and ep.steps == 3 and ep.policy_errors == 3
    register_policy("broken", lambda spec, overrides=None: (lambda t, s: Broken()))
    assert evaluate(make_policy_factory("broken"), [task], seeds=[0], max_steps=2).sr_mean == 0.0
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy_factory("no-such-policy")
    with pytest.raises(FileNotFoundError, match="not a DederPolicy directory"):
        make_policy_factory(str(cats[1]))  # a directory without checkpoints
    with pytest.raises(ValueError, match="at least one seed"):
        evaluate(make_policy_factory("expert"), [task], seeds=[])


def test_cli_eval_and_data_build(tmp_path):
    cmd = [sys.executable, "-m", "deder_training.cli"]
    out = subprocess.run(cmd + ["data", "build", "--out", str(tmp_path / "d"), "--n", "7", "--seen", "7",
                                "--unseen-spatial", "7", "--unseen-environment", "7"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    out = subprocess.run(cmd + ["eval", "--policy", "expert", "--categories", str(tmp_path / "d" / "categories"),
                                "--category", "train", "unseen_environment", "--seeds", "0",
                                "--out", str(tmp_path / "e")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "SR 100.0" in out.stdout
    assert set(json.loads((tmp_path / "e" / "results.json").read_text())["results"]) == {"train", "unseen_environment"}


def test_checkpoint_directory_plugs_in_deder_policy(cats, tmp_path):
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from deder_training.learning.model_sizes import build_planning_policy, build_reasoning_policy
    from deder_training.learning.tokenization import train_domain_tokenizer

    categories, _ = cats
    tasks = categories["train"][:2]
    tok = train_domain_tokenizer([t.description for t in tasks] + ["GotoLocation CounterTop End"])
    from deder_kg_node.graph import KGConfig

    from deder_training.evaluation.policy_dir import write_policy_dir

    write_policy_dir(tmp_path / "policy", build_reasoning_policy("tiny", tok, seed=0),
                     build_planning_policy("tiny", tok, seed=0), KGConfig(encoder="lexical"))
    res = evaluate(make_policy_factory(str(tmp_path / "policy")), tasks, seeds=[0], max_steps=2)
    assert len(res.episodes) == 2 and all(1 <= e.steps <= 2 for e in res.episodes)


def test_eval_serves_the_policys_serving_json_and_records_each_override(cats, tmp_path):
    """`deder eval --policy DIR` prints the one line of what it serves; a flag overrides serving.json and
    results.json says which; `deder serving init` writes a serving.json for a folder without one, and a
    corrupt one is one error line."""
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from deder_kg_node.graph import KGConfig

    from deder_training.evaluation.policy_dir import write_kg_config
    from deder_training.learning.model_sizes import build_planning_policy, build_reasoning_policy
    from deder_training.learning.tokenization import train_domain_tokenizer

    _, root = cats
    policy = tmp_path / "old_policy"  # exported before serving.json existed
    tok = train_domain_tokenizer(["GotoLocation CounterTop End", "put a mug in the sink"])
    build_reasoning_policy("tiny", tok, seed=0).save_pretrained(policy / "reasoner")
    build_planning_policy("tiny", tok, seed=0).save_pretrained(policy / "planner")
    write_kg_config(policy, KGConfig(encoder="lexical"))
    cmd = [sys.executable, "-m", "deder_training.cli"]
    run = lambda *argv: subprocess.run(cmd + list(argv), capture_output=True, text=True, timeout=300)  # noqa: E731
    evaluate_args = ("eval", "--policy", str(policy), "--categories", str(root / "categories"), "--category",
                     "train", "--limit", "2", "--seeds", "0", "--out", str(tmp_path / "e"))
    refused = run(*evaluate_args)
    assert refused.returncode == 1 and "deder serving init" in refused.stderr and "Traceback" not in refused.stderr

    made = run("serving", "init", str(policy), "--set", "max_steps=4")
    assert made.returncode == 0, made.stderr
    assert json.loads((policy / "serving.json").read_text())["max_steps"] == 4
    assert "grammar, the checkpoint's beams, rules all" in run("serving", "show", str(policy)).stdout

    out = run(*evaluate_args, "--guard", "off", "--constrained", "on")
    assert out.returncode == 0, out.stderr
    assert f"deder eval: serving {policy.resolve()}: grammar, " in out.stdout
    assert "rules all" not in out.stdout and ",search_memory," in out.stdout and 'overrides: guard=false' in out.stdout
    config = json.loads((tmp_path / "e" / "results.json").read_text())["config"]
    assert config["serving_overrides"] == {"guard": False}  # --constrained on is serving.json's own value
    assert config["serving"]["guard"] is False and config["serving"]["max_steps"] == 4
    episodes = [json.loads(line) for line in (tmp_path / "e" / "episodes.jsonl").read_text().splitlines()]
    assert episodes and all(e["steps"] <= 4 for e in episodes)  # serving.json's step cap

    (policy / "serving.json").write_text('{"format": "deder-serving/1", "num_beams": 0}')
    bad = run(*evaluate_args)
    assert bad.returncode == 1 and "Traceback" not in bad.stderr
    assert bad.stderr.startswith("deder eval: error: ") and "'num_beams' must be a positive integer" in bad.stderr
