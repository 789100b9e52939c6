"""The compact decode loop must write exactly what the HF-module loop writes."""

import pytest
import torch
from deder_reasoner_node.decoding import greedy_decode
from deder_reasoner_node.fast_decoder import fast_greedy_decode


@pytest.mark.parametrize("seed", [0, 1])
def test_fast_decoder_matches_hf_modules(make_reasoner, records, seed) -> None:
    policy = make_reasoner(trained=True, max_new_tokens=10)
    with torch.no_grad():
        rows = records[seed : seed + 3]
        z, mask = policy.prompted_encodings([r["task"] for r in rows], [r["subgraph"] for r in rows])
        z, mask = z.flatten(0, 1), mask.flatten(0, 1).long()
        prompt = policy.decoder_prompt.repeat(len(rows), 1, 1)
        ref = greedy_decode(policy.backbone, z, mask, prompt, 10)
        fast = fast_greedy_decode(policy.backbone, z, mask, prompt, 10)
    assert fast == ref and any(ref)
    assert len({len(r) for r in ref}) > 1  # rows really ended at different lengths


def test_policy_output_is_the_same_with_either_loop(make_reasoner, records) -> None:
    policy = make_reasoner(trained=True)
    row = records[4]
    fast = policy.generate(row["task"], row["subgraph"])
    policy.decode_impl = "hf"
    assert policy.generate(row["task"], row["subgraph"]) == fast


def test_bfloat16_inference_runs_end_to_end(make_reasoner, records) -> None:
    """Every mask and bias follows the model dtype, so a bf16 policy generates without dtype errors."""
    policy = make_reasoner(trained=True).to(torch.bfloat16)
    row = records[1]
    out = policy.generate(row["task"], row["subgraph"])
    assert len(out) == policy.config.m and all(isinstance(r, str) for r in out)
