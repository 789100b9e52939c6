"""Data-parallel training (deder_training.learning.workers): the parts of a step add up to the one-process step,
two torchrun workers (gloo, CPU) reach one process's weights, and a stopped run resumes on another count."""

import copy
import json
import os
import random
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from deder_msgs_py.prompts import reasoner_input
from deder_reasoner_node.configuration_reasoner import ReasonerConfig
from safetensors.torch import load_file

from deder_training.data.synthetic_steps import synthetic_records
from deder_training.learning import workers
from deder_training.learning.distill import DistillConfig, reasoner_terms
from deder_training.learning.model_sizes import build_reasoning_policy
from deder_training.learning.pretrain import pretrain_copy
from deder_training.learning.tokenization import tokenizer_from_records

SCRIPT = Path(__file__).with_name("dp_train.py")


@pytest.fixture
def float64():
    torch.set_num_threads(1)
    before = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)  # so that two orders of summation agree to ~1e-13
    yield synthetic_records(n_episodes=6, seed=2)
    torch.set_default_dtype(before)


def _grads(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {n: p.grad.clone() for n, p in module.named_parameters() if p.grad is not None}


@pytest.mark.parametrize("parts", [2, 3, 7])
def test_the_parts_of_a_reasoner_step_add_up_to_the_whole_step(float64, parts) -> None:
    rows = float64
    policy = build_reasoning_policy("tiny", tokenizer_from_records(rows),
                                    ReasonerConfig(prompt_length=4, contrastive_weight=1.0)).eval()
    batch = random.Random(5).sample(range(len(rows)), 6)

    def step(n_parts: int) -> tuple[dict[str, float], dict[str, torch.Tensor]]:
        policy.zero_grad()
        totals: dict[str, float] = {}
        for part in range(n_parts):
            terms = reasoner_terms(policy, rows, batch, random.Random(7), part=part, parts=n_parts)
            if terms["loss"].requires_grad:
                terms["loss"].backward()
            for k, v in terms.items():
                totals[k] = totals.get(k, 0.0) + float(v.detach())
        return totals, _grads(policy)

    whole, whole_grads = step(1)
    split, split_grads = step(parts)
    assert whole["l_con"] > 0.0
    for key in ("l_rtn", "l_con", "loss"):
        assert split[key] == pytest.approx(whole[key], rel=1e-6), key  # log-softmax runs in float32
    assert split_grads.keys() == whole_grads.keys()
    for name, grad in whole_grads.items():
        assert float((split_grads[name] - grad).norm()) <= 1e-9 * float(grad.norm()) + 1e-12, name


def test_gradient_accumulation_gives_the_one_pass_update(float64) -> None:
    """Copy pretraining and the Φ_P loss cut into parts: the same weights as one pass over the batch."""
    rows = float64
    policy = build_reasoning_policy("tiny", tokenizer_from_records(rows), ReasonerConfig(prompt_length=4))
    texts = [reasoner_input(r["task"], r["subgraph"]) for r in rows]
    one, four = copy.deepcopy(policy.backbone), copy.deepcopy(policy.backbone)
    losses_one = pretrain_copy(one, policy.tokenizer, texts, 3, progress=False)
    losses_four = pretrain_copy(four, policy.tokenizer, texts, 3, progress=False, grad_accum=4)
    assert losses_four == pytest.approx(losses_one, rel=1e-9)
    for (name, a), (_, b) in zip(one.state_dict().items(), four.state_dict().items(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-9, atol=1e-11, msg=name)
    assert losses_one[-1] < losses_one[0]


def test_precision_and_accumulation_are_validated() -> None:
    with pytest.raises(ValueError, match="fp16 needs a CUDA device"):
        DistillConfig(mixed_precision="fp16")
    with pytest.raises(ValueError, match="mixed precision must be one of"):
        DistillConfig(mixed_precision="int8")
    with pytest.raises(ValueError, match="grad_accum must be >= 1"):
        DistillConfig(grad_accum=0)
    assert workers.split(list(range(5)), 2) == [[0, 2, 4], [1, 3]]
    assert workers.current().world == 1 and workers.current().main


def test_bf16_autocast_trains_on_the_cpu() -> None:
    """--mixed-precision bf16 runs the loops under autocast on a CPU (the GPU path is the same code)."""
    torch.set_num_threads(1)
    rows = synthetic_records(n_episodes=4, seed=2)
    from deder_training.learning.distill import train_planning_policy, train_reasoning_policy

    config = DistillConfig(reasoner_steps=2, planner_steps=2, batch_size=4, planner_batch_size=8, progress=False,
                           mixed_precision="bf16", reasoner=ReasonerConfig(prompt_length=4, max_new_tokens=8))
    reasoner = train_reasoning_policy(rows, config)
    planner = train_planning_policy(rows, reasoner, config)
    assert all(torch.isfinite(torch.tensor(m["loss"])) for m in [*reasoner.metrics, *planner.metrics])
    assert next(reasoner.parameters()).dtype == torch.float32  # autocast, not a cast of the weights


def _run(out: Path, nproc: int, *extra: str) -> dict:
    """tests/dp_train.py under torchrun (``nproc`` > 1) or as one plain process; its metrics."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    env.pop("WORLD_SIZE", None)
    launcher = [sys.executable] if nproc == 1 else [sys.executable, "-m", "torch.distributed.run", "--standalone",
                                                    f"--nproc_per_node={nproc}"]
    done = subprocess.run([*launcher, str(SCRIPT), str(out), "--float64", *extra], env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    return json.loads((out / "metrics.json").read_text())


def _assert_same_weights(a: Path, b: Path) -> None:
    wa, wb = load_file(a / "weights.safetensors"), load_file(b / "weights.safetensors")
    assert wa.keys() == wb.keys() and any(k.startswith("planner.") for k in wa)
    for name, tensor in wa.items():
        assert tensor.dtype == torch.float64
        torch.testing.assert_close(wb[name], tensor, rtol=1e-9, atol=1e-10, msg=name)


@pytest.mark.slow
def test_two_torchrun_workers_reach_one_process_weights_and_resume_on_one(tmp_path) -> None:
    """torchrun --nproc_per_node 2 (gloo) with gradient accumulation 2 (4 parts a step) against one
    process over the same global batches: copy pretraining, Φ_R, Φ_R's rationales and Φ_P give the
    same weights (float64, 1e-9). Then the two-worker run, stopped after Φ_R's step 2 checkpoint,
    is finished by one process and again reaches those weights."""
    one = _run(tmp_path / "one", 1)
    two = _run(tmp_path / "two", 2, "--grad-accum", "2")
    assert one["world"] == 1 and two["world"] == 2
    _assert_same_weights(tmp_path / "one", tmp_path / "two")
    for loop in ("reasoner", "planner"):
        assert [m["step"] for m in two[loop]] == [m["step"] for m in one[loop]]
        for a, b in zip(one[loop], two[loop], strict=True):
            assert b["loss"] == pytest.approx(a["loss"], rel=1e-6)
    # Stop the two-worker run right after Φ_R's step-2 checkpoint: what a kill there leaves behind.
    run = tmp_path / "two" / "run"
    checkpoints = run / "reasoner" / "checkpoints"
    import shutil

    shutil.rmtree(checkpoints / "000004")
    (checkpoints / "last").unlink()
    (checkpoints / "last").symlink_to("000002")
    shutil.rmtree(run / "planner")
    (tmp_path / "two" / "weights.safetensors").unlink()
    resumed = _run(tmp_path / "two", 1)
    assert resumed["world"] == 1 and [m["step"] for m in resumed["reasoner"]] == [1, 2, 3, 4]
    _assert_same_weights(tmp_path / "one", tmp_path / "two")


@pytest.mark.slow
def test_deder_pipeline_under_torchrun_then_resumed_by_one_process(tmp_path) -> None:
    """`torchrun --nproc_per_node 2 -m deder_training.cli pipeline` (with an aggregation round, whose
    rollouts run on the main process between two training stages): every stage finishes once, the
    checkpoints are the one-process layout, and a plain `deder pipeline` rerun finds every stage done."""
    flags = ["pipeline", "--out", str(tmp_path / "run"), "--trajectories", "4", "--train-size", "2", "--seen-size", "2",
             "--unseen-spatial-size", "2", "--unseen-environment-size", "2", "--reasoner-steps", "2",
             "--planner-steps", "2", "--copy-pretrain-steps", "2", "--batch-size", "2", "--eval-limit", "1",
             "--max-steps", "3", "--kg-encoder", "lexical", "--threads", "1", "--dagger-rounds", "1",
             "--dagger-reasoner-steps", "2", "--dagger-planner-steps", "2"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    env.pop("WORLD_SIZE", None)
    two = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2", "-m",
                          "deder_training.cli", *flags], env=env, capture_output=True, text=True, timeout=900)
    assert two.returncode == 0, two.stdout[-3000:] + two.stderr[-3000:]
    assert "2 data-parallel workers" in two.stdout
    ran = [line for line in two.stdout.splitlines() if "] running -> " in line]
    assert len(ran) == len(set(ran)) == 4 + 2 + 3 + 1  # each stage once, not once per worker
    run = tmp_path / "run" / "seed0"
    for stage in ("reasoner", "planner", "round1/reasoner", "round1/planner"):
        assert (run / stage / "stage.json").is_file() and (run / stage / "final" / "model.safetensors").is_file()
        assert (run / stage / Path(stage).name / "checkpoints" / "last").resolve().name == "000002"
    results = tmp_path / "run" / "eval" / "constrained" / "results.json"
    reference = results.read_bytes()
    one = subprocess.run([sys.executable, "-m", "deder_training.cli", *flags], env=env, capture_output=True, text=True,
                         timeout=600)
    assert one.returncode == 0, one.stderr[-3000:]
    assert "running" not in one.stdout and one.stdout.count("done already, skipping") == 4 + 2 + 3 + 1
    # The evaluation again with two processes playing the episodes (not part of the fingerprint, so the
    # stage is redone by hand): the same results.json.
    (tmp_path / "run" / "eval" / "stage.json").unlink()
    again = subprocess.run([sys.executable, "-m", "deder_training.cli", *flags, "--eval-workers", "2"], env=env,
                           capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "[eval] running" in again.stdout and results.read_bytes() == reference
