"""The attention module Ψ of Φ_R: ẑ = z + α(Ψ_c(z) + Ψ_g(z)) over the m prompted KG encodings.

Ψ_c is a causal attention *across rationale slots*: at every encoder position, slot i attends to the
same position in slots ≤ i, mirroring how the teacher answered query i after queries < i. Ψ_g is a gated
self-attention *within* each slot (a learnable sigmoid gate on its output, as in gated attention
units) that emphasises the tokens each rationale needs. Neither lets slot i see a later slot, so the
whole of Ψ is causal in the slot index. Ψ_a (``plain``) is the unmasked cross-slot attention.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class _RMSNorm(nn.Module):
    """T5-style RMS norm (no mean subtraction, no bias), so Ψ sees inputs on the backbone's scale."""

    def __init__(self, dim: int, eps: float = 1e-6) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.ones(dim))
        self.eps = eps

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.rms_norm(x, (x.shape[-1],), self.weight, self.eps)


class _Attention(nn.Module):
    """One multi-head attention layer over the second-to-last axis, with a boolean allow-mask."""

    def __init__(self, dim: int, heads: int, gated: bool) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"Ψ: d_model {dim} is not divisible by psi_heads {heads}")
        self.heads = heads
        self.norm = _RMSNorm(dim)
        self.qkv = nn.Linear(dim, 3 * dim, bias=False)
        self.out = nn.Linear(dim, dim, bias=False)
        self.gate = nn.Linear(dim, dim) if gated else None
        nn.init.normal_(self.qkv.weight, std=dim**-0.5)
        nn.init.normal_(self.out.weight, std=0.02)

    def forward(self, x: torch.Tensor, allow: torch.Tensor | None) -> torch.Tensor:
        """x: (N, S, d); allow: (N, S, S) bool (query row, key column) or None for full attention."""
        n, s, d = x.shape
        h = self.norm(x)
        q, k, v = self.qkv(h).view(n, s, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        mask = None if allow is None else allow[:, None]  # (N, 1, S, S), broadcast over heads
        o = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # (N, H, S, d/H)
        o = self.out(o.transpose(1, 2).reshape(n, s, d))
        if self.gate is not None:
            o = torch.sigmoid(self.gate(h)) * o
        return o


class PromptedAttention(nn.Module):
    """Ψ with its ablations as switches: causal_gated, causal, gated, none, plain."""

    def __init__(self, dim: int, heads: int, variant: str, alpha: float) -> None:
        super().__init__()
        self.variant = variant
        self.alpha = alpha
        self.causal = _Attention(dim, heads, gated=False) if variant in ("causal_gated", "causal") else None
        self.gated = _Attention(dim, heads, gated=True) if variant in ("causal_gated", "gated") else None
        self.plain = _Attention(dim, heads, gated=False) if variant == "plain" else None

    def forward(self, z: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """z: (B, m, T, d) encoder outputs of the m prompted slots; mask: (B, m, T) bool valid tokens."""
        if self.variant == "none":
            return z
        b, m, t, d = z.shape
        update = torch.zeros_like(z)
        if self.causal is not None or self.plain is not None:
            layer = self.causal if self.causal is not None else self.plain
            across = z.transpose(1, 2).reshape(b * t, m, d)  # (B*T, m, d): one slot sequence per position
            valid = mask.transpose(1, 2).reshape(b * t, m)
            allow = valid[:, None, :].expand(b * t, m, m)
            if bool(valid.all()) and self.causal is None:
                allow = None
            elif self.causal is not None:
                allow = allow & torch.ones(m, m, dtype=torch.bool, device=z.device).tril()
            if allow is not None:
                # A query whose keys are all padding would give NaN; letting it see itself keeps it finite.
                allow = allow | torch.eye(m, dtype=torch.bool, device=z.device)
            out = layer(across, allow)
            update = update + out.view(b, t, m, d).transpose(1, 2)
        if self.gated is not None:
            within = z.reshape(b * m, t, d)  # (B*m, T, d): one token sequence per slot
            valid = mask.reshape(b * m, t)
            if bool(valid.all()):
                allow = None  # no padding (the usual single-step case): SDPA's unmasked fast path
            else:
                allow = valid[:, None, :].expand(b * m, t, t) | torch.eye(t, dtype=torch.bool, device=z.device)
            update = update + self.gated(within, allow).view(b, m, t, d)
        return z + self.alpha * update
