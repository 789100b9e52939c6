"""Evaluation over processes and machines: `--workers 2` and merged `--shard K/N` files write the
results.json of one process, byte for byte; merge refuses incomplete or mixed shard sets."""

import functools
import json
import os
import subprocess
import sys

import pytest

from deder_training.data.categories import build_and_save, load_categories
from deder_training.data.expert_dataset import build_expert_dataset
from deder_training.evaluation.harness import evaluate_categories, make_policy_factory
from deder_training.evaluation.shards import merge, parse_shard

SIZES = {"train": 6, "seen": 6, "unseen_spatial": 6, "unseen_environment": 4}


@pytest.fixture(scope="module")
def cats(tmp_path_factory):
    root = tmp_path_factory.mktemp("shards")
    jsonl = build_expert_dataset(root / "expert", n_trajectories=6, seed=3)
    return build_and_save(root / "categories", jsonl, sizes=SIZES, seed=3)


def _evaluate(cats, out, **kw):
    categories = load_categories(cats)
    builder = functools.partial(make_policy_factory, "random")
    factory = builder() if kw.get("workers", 1) == 1 and "shard" not in kw else None
    return evaluate_categories(factory, categories, out, seeds=[0, 1, 2], max_steps=8,
                               config={"policy": "random"}, builder=builder, **kw)


def test_random_policy_workers_and_shards_match_one_process(cats, tmp_path) -> None:
    one = _evaluate(cats, tmp_path / "one")
    assert 0.0 < max(r["gc_mean"] for r in one["results"].values())  # outcomes differ between episodes
    _evaluate(cats, tmp_path / "two", workers=2)
    for k in range(3):
        _evaluate(cats, tmp_path / "shards", shard=(k, 3))
    assert sorted(p.name for p in (tmp_path / "shards").iterdir()) == [f"shard-{k}-of-3.json" for k in range(3)]
    merge([tmp_path / "shards"], tmp_path / "merged")
    reference = (tmp_path / "one" / "results.json").read_bytes()
    assert (tmp_path / "two" / "results.json").read_bytes() == reference
    assert (tmp_path / "merged" / "results.json").read_bytes() == reference


def test_merge_refuses_missing_repeated_and_foreign_shards(cats, tmp_path) -> None:
    for k in range(2):
        _evaluate(cats, tmp_path / "a", shard=(k, 2))
    with pytest.raises(ValueError, match=r"shards \[1\] of 2 are missing"):
        merge([tmp_path / "a" / "shard-0-of-2.json"], tmp_path / "m")
    with pytest.raises(ValueError, match="given twice"):
        merge([tmp_path / "a", tmp_path / "a" / "shard-0-of-2.json"], tmp_path / "m")
    categories = load_categories(cats)
    evaluate_categories(None, categories, tmp_path / "b", seeds=[0], max_steps=8, config={"policy": "random"},
                        builder=functools.partial(make_policy_factory, "random"), shard=(1, 2))
    with pytest.raises(ValueError, match="another evaluation"):
        merge([tmp_path / "a" / "shard-0-of-2.json", tmp_path / "b" / "shard-1-of-2.json"], tmp_path / "m")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(ValueError, match="not a deder eval shard file"):
        merge([tmp_path / "bad.json"], tmp_path / "m")
    with pytest.raises(ValueError, match="no such shard file or folder"):
        merge([tmp_path / "m"], tmp_path / "m")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no shard files"):
        merge([tmp_path / "empty"], tmp_path / "m")
    for text in ("2/2", "1", "a/b", "-1/3"):
        with pytest.raises(ValueError, match="K/N"):
            parse_shard(text)
    assert not (tmp_path / "m" / "results.json").exists()


@pytest.mark.slow
def test_deder_eval_of_a_checkpoint_with_workers_and_merged_shards(cats, tmp_path) -> None:
    """The learned policy (lockstep, batched Φ_R/Φ_P calls) through the CLI: --workers 2 and two
    merged shards give the bytes of --workers 1."""
    import torch
    from deder_kg_node.graph import KGConfig
    from deder_msgs_py.serving import Serving

    from deder_training.evaluation.policy_dir import export_policy
    from deder_training.learning.model_sizes import build_planning_policy, build_reasoning_policy
    from deder_training.learning.tokenization import train_domain_tokenizer

    torch.set_num_threads(1)
    tasks = [t for ts in load_categories(cats).values() for t in ts]
    tok = train_domain_tokenizer([t.description for t in tasks] + ["GotoLocation CounterTop End PickupObject"])
    build_reasoning_policy("tiny", tok, seed=0).save_pretrained(tmp_path / "run" / "reasoner" / "final")
    build_planning_policy("tiny", tok, seed=0).save_pretrained(tmp_path / "run" / "planner" / "final")
    policy = export_policy(tmp_path / "run", KGConfig(), Serving())  # the DederPolicy folder a pipeline exports
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    base = [sys.executable, "-m", "deder_training.cli", "eval", "--policy", str(policy), "--categories",
            str(cats), "--limit", "3", "--seeds", "0", "1", "--max-steps", "3", "--constrained"]

    def deder(*extra: str) -> None:
        done = subprocess.run([*base, *extra], env=env, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr[-3000:]

    deder("--out", str(tmp_path / "one"))
    deder("--out", str(tmp_path / "two"), "--workers", "2")
    for k in range(2):
        deder("--out", str(tmp_path / "shards"), "--shard", f"{k}/2")
    done = subprocess.run([sys.executable, "-m", "deder_training.cli", "eval", "merge", "--out",
                           str(tmp_path / "merged"), str(tmp_path / "shards")], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    reference = (tmp_path / "one" / "results.json").read_bytes()
    report = json.loads(reference)
    assert sum(r["n_tasks"] for r in report["results"].values()) == 12 and report["config"]["constrained"] is True
    assert (tmp_path / "two" / "results.json").read_bytes() == reference
    assert (tmp_path / "merged" / "results.json").read_bytes() == reference
