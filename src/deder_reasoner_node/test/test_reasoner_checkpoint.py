"""Φ_R checkpoints: identical outputs after a round trip, clear errors for broken directories."""

import json

import pytest
import torch
from deder_pretrained.checkpoint import CheckpointError, write_manifest
from deder_reasoner_node.modeling_reasoner import ReasoningPolicy


@pytest.fixture
def saved(make_reasoner, tmp_path):
    policy = make_reasoner(trained=True)  # trained pools: a load that skipped them would show
    return policy, policy.save_pretrained(tmp_path / "phi_r", {"steps": 3}, {"records_sha256": "abc"})


def test_round_trip_gives_identical_outputs(saved, records) -> None:
    policy, path = saved
    loaded = ReasoningPolicy.from_pretrained(path)
    for row in records[:3]:
        out = policy.generate(row["task"], row["subgraph"])
        assert all(out) and loaded.generate(row["task"], row["subgraph"]) == out
    rows = records[:2]
    args = ([r["task"] for r in rows], [r["subgraph"] for r in rows])
    with torch.no_grad():
        policy.eval()
        z_a, m_a = policy.prompted_encodings(*args)
        z_b, m_b = loaded.prompted_encodings(*args)
        ll_a = policy.rationale_log_likelihood(z_a, m_a, [r["rationales"] for r in rows])
        ll_b = loaded.rationale_log_likelihood(z_b, m_b, [r["rationales"] for r in rows])
    assert torch.equal(z_a, z_b) and torch.equal(ll_a, ll_b)
    assert loaded.config == policy.config
    assert json.loads((path / "data_hashes.json").read_text()) == {"records_sha256": "abc"}


def test_missing_file_is_named(saved) -> None:
    _, path = saved
    (path / "prompt_pools.safetensors").unlink()
    with pytest.raises(CheckpointError, match="prompt_pools.safetensors"):
        ReasoningPolicy.from_pretrained(path)


def test_missing_directory_is_reported(tmp_path) -> None:
    with pytest.raises(CheckpointError, match="does not exist"):
        ReasoningPolicy.from_pretrained(tmp_path / "nowhere")


def test_corrupt_weights_are_caught_by_the_manifest(saved) -> None:
    _, path = saved
    blob = bytearray((path / "model.safetensors").read_bytes())
    blob[-10] ^= 0xFF
    (path / "model.safetensors").write_bytes(bytes(blob))
    with pytest.raises(CheckpointError, match="corrupt"):
        ReasoningPolicy.from_pretrained(path)


def test_unparseable_safetensors_is_reported_even_with_a_matching_manifest(saved) -> None:
    _, path = saved
    (path / "model.safetensors").write_bytes(b"not a safetensors file")
    write_manifest(path, "reasoning_policy")
    with pytest.raises(CheckpointError, match="corrupt safetensors"):
        ReasoningPolicy.from_pretrained(path)


def test_config_mismatch_is_reported(saved) -> None:
    _, path = saved
    meta = json.loads((path / "policy_config.json").read_text())
    meta["reasoner"]["prompt_length"] = 5  # the stored pools hold 4 tokens per slot
    (path / "policy_config.json").write_text(json.dumps(meta))
    write_manifest(path, "reasoning_policy")
    with pytest.raises(CheckpointError, match="config mismatch"):
        ReasoningPolicy.from_pretrained(path)


def test_planner_checkpoint_is_not_a_reasoner(saved) -> None:
    _, path = saved
    write_manifest(path, "planning_policy")
    with pytest.raises(CheckpointError, match="expected 'reasoning_policy'"):
        ReasoningPolicy.from_pretrained(path)
