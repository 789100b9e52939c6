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


def test_teacher_forcing_gives_hf_log_likelihoods_and_gradients(make_reasoner, records) -> None:
    """L_Rtn through the compact teacher-forced decoder: the HF stack's log-likelihoods (1e-4) and the
    same gradient on every parameter, from a policy whose decoder is trained (not at its init)."""
    policy = make_reasoner(trained=True).train()
    rows = records[:4]

    def run(impl: str) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        policy.decode_impl = impl
        policy.zero_grad(set_to_none=True)
        z, mask = policy.prompted_encodings([r["task"] for r in rows], [r["subgraph"] for r in rows])
        ll = policy.rationale_log_likelihood(z, mask, [r["rationales"] for r in rows])
        (-ll.sum()).backward()
        return ll.detach(), {k: p.grad.clone() for k, p in policy.named_parameters() if p.grad is not None}

    ref_ll, ref_grad = run("hf")
    fast_ll, fast_grad = run("fast")
    assert ref_ll.shape == (4, policy.config.m) and bool((ref_ll < 0).all())
    torch.testing.assert_close(fast_ll, ref_ll, atol=1e-4, rtol=1e-5)
    assert fast_grad.keys() == ref_grad.keys() and any("decoder" in k for k in ref_grad)
    for name, grad in ref_grad.items():
        torch.testing.assert_close(fast_grad[name], grad, atol=1e-4, rtol=1e-3, msg=name)


def test_a_backbone_with_dropout_trains_through_hf_stack(make_reasoner, records, monkeypatch) -> None:
    """Dropout (pretrained t5-small's config) is HF's: the compact loop, which has none, is not used."""
    import deder_reasoner_node.modeling_reasoner as modeling

    policy = make_reasoner(trained=False).train()
    policy.backbone.config.dropout_rate = 0.1
    monkeypatch.setattr(modeling, "teacher_forced_layers", lambda *a: pytest.fail("compact loop used with dropout"))
    rows = records[:2]
    z, mask = policy.prompted_encodings([r["task"] for r in rows], [r["subgraph"] for r in rows])
    assert policy.rationale_log_likelihood(z, mask, [r["rationales"] for r in rows]).shape == (2, policy.config.m)
