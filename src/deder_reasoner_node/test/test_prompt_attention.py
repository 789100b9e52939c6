"""Ψ: the causal mask blocks later rationale slots, the gated attention stays within a slot."""

import pytest
import torch
from deder_reasoner_node.prompt_attention import PromptedAttention

B, M, T, D = 2, 7, 5, 32


def _pair(variant: str, slot: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Ψ(z) and Ψ(z') where z' differs from z only in rationale slot ``slot``."""
    torch.manual_seed(0)
    psi = PromptedAttention(D, 4, variant, alpha=0.5)
    for p in psi.parameters():  # larger weights than the init so any leak is far above float noise
        torch.nn.init.normal_(p, std=0.5)
    z = torch.randn(B, M, T, D)
    z2 = z.clone()
    z2[:, slot] += torch.randn(B, T, D)
    mask = torch.ones(B, M, T, dtype=torch.bool)
    return psi(z, mask), psi(z2, mask), mask


@pytest.mark.parametrize("variant", ["causal_gated", "causal"])
def test_causal_mask_blocks_later_slots(variant: str) -> None:
    out, out2, _ = _pair(variant, slot=4)
    torch.testing.assert_close(out[:, :4], out2[:, :4], rtol=0, atol=0)  # slots < 4 never see slot 4
    assert (out[:, 5:] - out2[:, 5:]).abs().max() > 1e-3  # slots > 4 do see it


def test_plain_attention_sees_every_slot() -> None:
    out, out2, _ = _pair("plain", slot=4)
    assert (out[:, :4] - out2[:, :4]).abs().max() > 1e-3


def test_gated_attention_stays_within_its_slot() -> None:
    out, out2, _ = _pair("gated", slot=2)
    changed = [(out[:, i] - out2[:, i]).abs().max().item() > 0 for i in range(M)]
    assert changed == [i == 2 for i in range(M)]


def test_none_is_identity_and_alpha_scales_the_update() -> None:
    z = torch.randn(B, M, T, D)
    mask = torch.ones(B, M, T, dtype=torch.bool)
    assert torch.equal(PromptedAttention(D, 4, "none", 0.5)(z, mask), z)
    torch.manual_seed(1)
    half = PromptedAttention(D, 4, "causal_gated", 0.5)
    torch.manual_seed(1)
    full = PromptedAttention(D, 4, "causal_gated", 1.0)
    torch.testing.assert_close(full(z, mask) - z, 2 * (half(z, mask) - z))


def test_padding_gives_finite_outputs() -> None:
    psi = PromptedAttention(D, 4, "causal_gated", 0.5)
    z = torch.randn(B, M, T, D)
    mask = torch.ones(B, M, T, dtype=torch.bool)
    mask[0, :, 3:] = False  # trailing padding in every slot of step 0
    mask[1, 2] = False  # a slot that is all padding
    assert torch.isfinite(psi(z, mask)).all()


def test_bad_head_count_is_rejected() -> None:
    with pytest.raises(ValueError, match="not divisible"):
        PromptedAttention(30, 4, "causal", 0.5)
