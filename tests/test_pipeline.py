"""The main job end to end on a tiny budget: every stage produces its outputs, and a rerun resumes."""

import json
from dataclasses import replace

import pytest
import torch
from deder_kg_node.graph import KGConfig

from deder_training.data.categories import load_categories
from deder_training.evaluation.harness import evaluate, make_policy_factory
from deder_training.pipeline import PipelineConfig, run_pipeline
from deder_training.pipeline_config import DataConfig, EvalConfig, default_train


@pytest.mark.slow
def test_pipeline_runs_end_to_end_and_resumes(tmp_path):
    torch.set_num_threads(1)
    config = PipelineConfig(
        out=str(tmp_path / "run"), data=DataConfig(n_trajectories=6), train_seeds=(0, 1), max_steps=4,
        eval=EvalConfig(category_sizes={"train": 3, "seen": 3, "unseen_spatial": 3, "unseen_environment": 2},
                        constrained="both"),
        train=replace(default_train(), reasoner_steps=2, planner_steps=2, batch_size=2, copy_pretrain_steps=2),
        kg=KGConfig(encoder="lexical"), threads=1,
    )
    logs: list[str] = []
    eval_dir = run_pipeline(config, log=logs.append)
    report = json.loads((eval_dir / "results.json").read_text())
    assert set(report["results"]) == {"train", "seen", "unseen_spatial", "unseen_environment"}
    assert report["config"]["seeds"] == [0, 1]
    assert all(0.0 <= r["sr_mean"] <= 100.0 for r in report["results"].values())
    assert (eval_dir / "sr_gc.png").stat().st_size > 0
    assert report["config"]["constrained"] is False
    constrained = json.loads((eval_dir / "constrained" / "results.json").read_text())
    assert constrained["config"]["constrained"] is True and set(constrained["results"]) == set(report["results"])
    expert = json.loads((eval_dir / "reference" / "expert" / "results.json").read_text())["results"]
    random = json.loads((eval_dir / "reference" / "random" / "results.json").read_text())["results"]
    assert all(expert[c]["gc_mean"] >= random[c]["gc_mean"] for c in expert)
    for seed in (0, 1):
        policy = tmp_path / "run" / f"seed{seed}" / "policy"
        assert json.loads((policy / "kg_config.json").read_text())["encoder"] == "lexical"
        assert (policy / "reasoner" / "model.safetensors").exists()
        assert (policy / "planner" / "model.safetensors").exists()
    # The exported policy loads through the harness's registry and plays without errors.
    tasks = load_categories(tmp_path / "run" / "categories")["train"][:1]
    result = evaluate(make_policy_factory(str(tmp_path / "run" / "seed0" / "policy")), tasks, seeds=[0], max_steps=2)
    assert sum(e.policy_errors for e in result.episodes) == 0
    # Every stage ran once; the rerun skips them all.
    assert sum("running" in line for line in logs) == 4 + 2 * 2 + 1
    assert str(eval_dir / "constrained" / "results.json") in logs[-1]
    rerun: list[str] = []
    run_pipeline(config, log=rerun.append)
    assert not any("running" in line for line in rerun)
    assert sum("skipping" in line for line in rerun) == 4 + 2 * 2 + 1


def test_kg_stage_is_keyed_by_the_resolved_kg_config():
    """Spelling a default out keeps the kg stage's fingerprint; changing a default-valued field redoes it."""
    from deder_kg_node.graph import DEFAULT_PINNED

    from deder_training.pipeline import build_stages

    def kg_fingerprint(kg: dict) -> str:
        stages = build_stages(PipelineConfig(out="unused", kg=KGConfig(**kg)))
        return next(s.fingerprint()["config_sha256"] for s, _ in stages if s.name == "kg")

    implicit = kg_fingerprint({"encoder": "minilm"})
    assert kg_fingerprint({"encoder": "minilm", "pinned": tuple(DEFAULT_PINNED), "top_k": 32}) == implicit
    assert kg_fingerprint({"encoder": "minilm", "pinned": (*DEFAULT_PINNED, "Has")}) != implicit


def test_ground_task_redoes_the_students_and_keeps_the_data_stages():
    """--ground-task changes Φ_R's input: the training stages are redone, the data stages (expert, teacher,
    KG) are kept (eval is redone through its inputs, the new checkpoints)."""
    from deder_training.config_cli import with_values
    from deder_training.pipeline import build_stages

    def fingerprints(**kw) -> dict[str, str]:
        config = with_values(PipelineConfig(out="unused"), kw)
        return {s.name: s.fingerprint()["config_sha256"] for s, _ in build_stages(config)}

    plain, grounded = fingerprints(), fingerprints(**{"train.reasoner.ground_task": True})
    assert {n for n in plain if plain[n] != grounded[n]} == {"reasoner (seed 0)", "planner (seed 0)"}


def test_training_stages_are_keyed_by_their_whole_distill_config():
    """Each training stage's fingerprint is its whole DistillConfig (nested ReasonerConfig included): Φ_P's
    own budget redoes only Φ_P, a Φ_R field redoes both, a result-neutral one (grad_accum) neither."""
    from deder_training.config_cli import with_values
    from deder_training.learning.distill import DistillConfig
    from deder_training.pipeline import build_stages

    def fingerprints(**kw) -> dict[str, str]:
        config = with_values(PipelineConfig(out="unused"), kw)
        return {s.name: s.fingerprint()["config_sha256"] for s, _ in build_stages(config)}

    base = fingerprints()
    changed = lambda **kw: {n for n, h in fingerprints(**kw).items() if h != base[n]}  # noqa: E731
    assert changed(**{"train.planner_steps": 7}) == {"planner (seed 0)"}
    assert changed(**{"train.reasoner.prompt_length": 4}) == {"reasoner (seed 0)", "planner (seed 0)"}
    assert changed(**{"train.grad_accum": 2, "eval.workers": 3}) == set()
    assert changed(**{"eval.category_sizes": {"seen": 5}}) == {"categories"}
    assert changed(**{"teacher.max_new_tokens": 9}) == set()  # the oracle writes no tokens
    local, longer = fingerprints(**{"teacher.kind": "local"}), fingerprints(**{"teacher.kind": "local",
                                                                               "teacher.max_new_tokens": 9})
    assert {n for n in local if local[n] != longer[n]} == {"rationales"}
    assert changed(**{"data.n_trajectories": 5}) == {"expert"}  # the others through their inputs
    neutral = DistillConfig(output_dir="a", progress=False, save_every=5, log_every=3, grad_accum=2)
    assert neutral.fingerprint("reasoner") == DistillConfig().fingerprint("reasoner")
    assert "reasoner" in DistillConfig().fingerprint("reasoner") and "planner" not in DistillConfig().fingerprint("reasoner")
