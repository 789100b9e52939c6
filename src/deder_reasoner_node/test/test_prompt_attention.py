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


@pytest.mark.parametrize("variant", ["causal_gated", "causal", "gated", "plain"])
def test_shared_positions_give_the_same_output_and_gradients(variant: str) -> None:
    """Packed-encoder layout: text positions hold the same z in every slot; Ψ with ``shared`` computes
    them once and must match the full computation on every valid position, values and gradients."""
    torch.manual_seed(3)
    psi = PromptedAttention(D, 4, variant, alpha=0.5)
    for p in psi.parameters():
        torch.nn.init.normal_(p, std=0.5)
    t, lengths, prompt = 9, [5, 3], 2  # slot layout [θ_Pre (2); text (L_b); θ_Pos (2); padding]
    z = torch.randn(B, M, t, D)
    text = torch.randn(B, t, D)
    pos = torch.arange(t)[None]
    shared = (pos >= prompt) & (pos < prompt + torch.tensor(lengths)[:, None])  # (B, T)
    z = torch.where(shared[:, None, :, None], text[:, None], z).requires_grad_(True)
    mask = (pos < 2 * prompt + torch.tensor(lengths)[:, None])[:, None, :].expand(B, M, t)
    full = psi(z, mask)
    fast = psi(z, mask, shared)
    torch.testing.assert_close(fast[mask], full[mask], rtol=1e-5, atol=1e-5)
    weights = torch.randn_like(full) * mask[..., None]
    (g_full,) = torch.autograd.grad((full * weights).sum(), z)
    (g_fast,) = torch.autograd.grad((fast * weights).sum(), z)
    # Shared rows are one variable in the model (gathered from one encoder row): compare summed over slots.
    torch.testing.assert_close(g_fast.sum(1)[shared], g_full.sum(1)[shared], rtol=1e-4, atol=1e-4)
    own = ~shared[:, None, :].expand(B, M, t) & mask
    torch.testing.assert_close(g_fast[own], g_full[own], rtol=1e-4, atol=1e-4)
