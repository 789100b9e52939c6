"""The attention module Ψ of Φ_R: ẑ = z + α(Ψ_c(z) + Ψ_g(z)) over the m prompted KG encodings.

Ψ_c is a causal attention *across rationale slots*: at every encoder position, slot i attends to the
same position in slots ≤ i, mirroring how the teacher answered query i after queries < i. Ψ_g is a gated
self-attention *within* each slot (a learnable sigmoid gate on its output, as in gated attention
units) that emphasises the tokens each rationale needs. Neither lets slot i see a later slot, so the
whole of Ψ is causal in the slot index. Ψ_a (``plain``) is the unmasked cross-slot attention.

With the packed encoder the graph text's encodings are the same in every slot. ``shared`` marks those
positions and Ψ then computes what is the same for all slots only once, with the same result: across
slots, identical inputs attend to identical values, so Ψ_c (and Ψ_a) there is just out(v(norm(z)));
within a slot, the text rows' q/k/v and gate are the same in every slot, so only the attention itself
and its output projection run per slot. For m = 7, P = 8 and 89 text tokens this skips 534 of 903 rows.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from deder_pretrained.packed_linear import linear, pack, train_linear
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

    def linear(self, name: str, x: torch.Tensor) -> torch.Tensor:
        """One of the layer's projections (``qkv``, ``out``, ``gate``): at inference on its packed matrix, in
        training through ``train_linear``."""
        layer = getattr(self, name)
        if torch.is_grad_enabled():
            return train_linear(x, layer.weight, layer.bias)
        return linear(x, pack(self, name, layer.weight, bias=layer.bias))

    def forward(
        self, x: torch.Tensor, allow: torch.Tensor | None, projected: tuple[torch.Tensor, torch.Tensor] | None = None
    ) -> torch.Tensor:
        """x: (N, S, d); allow: (N, S, S) bool (query row, key column) or None for full attention.

        ``projected``: (qkv(norm(x)), gate(norm(x))) when the caller has them already (x is then unused).
        """
        qkv, gate = projected if projected is not None else self.project(x)
        n, s, three_d = qkv.shape
        d = three_d // 3
        q, k, v = qkv.view(n, s, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        mask = None if allow is None else allow[:, None]  # (N, 1, S, S), broadcast over heads
        o = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # (N, H, S, d/H)
        o = self.linear("out", o.transpose(1, 2).reshape(n, s, d))
        return o if gate is None else gate * o

    def project(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(qkv(norm(x)), sigmoid(gate(norm(x))) or None): the per-token part of the layer."""
        h = self.norm(x)
        return self.linear("qkv", h), (torch.sigmoid(self.linear("gate", h)) if self.gate is not None else None)

    def uniform(self, x: torch.Tensor) -> torch.Tensor:
        """The output where every key a query may see equals the query's own input: out(v(norm(x)))."""
        d = x.shape[-1]
        if torch.is_grad_enabled():
            qkv, gate = self.project(x)
            v = qkv[..., 2 * d :]
        else:  # only the values are read: project to them alone
            h = self.norm(x)
            v = linear(h, pack(self, "v", self.qkv.weight, rows=slice(2 * d, 3 * d)))
            gate = torch.sigmoid(self.linear("gate", h)) if self.gate is not None else None
        o = self.linear("out", v)
        return o if gate is None else gate * o


class PromptedAttention(nn.Module):
    """Ψ with its ablations as switches: causal_gated, causal, gated, none, plain."""

    def __init__(self, dim: int, heads: int, variant: str, alpha: float) -> None:
        super().__init__()
        self.variant = variant
        self.alpha = alpha
        self.causal = _Attention(dim, heads, gated=False) if variant in ("causal_gated", "causal") else None
        self.gated = _Attention(dim, heads, gated=True) if variant in ("causal_gated", "gated") else None
        self.plain = _Attention(dim, heads, gated=False) if variant == "plain" else None

    def forward(self, z: torch.Tensor, mask: torch.Tensor, shared: torch.Tensor | None = None) -> torch.Tensor:
        """z: (B, m, T, d) encoder outputs of the m prompted slots; mask: (B, m, T) bool valid tokens.

        ``shared``: optional (B, T) bool, positions where z and mask are the same in every slot (the packed
        encoder's text); the result is the same on every valid position, computed with less work.
        """
        if self.variant == "none":
            return z
        prompt = None if shared is None else self._prompt_positions(mask, shared)
        if prompt is not None:
            return z + self.alpha * self._packed_update(z, shared, prompt)
        b, m, t, d = z.shape
        update = torch.zeros_like(z)
        if self.causal is not None or self.plain is not None:
            layer = self.causal if self.causal is not None else self.plain
            across = z.transpose(1, 2).reshape(b * t, m, d)  # (B*T, m, d): one slot sequence per position
            valid = mask.transpose(1, 2).reshape(b * t, m)
            allow = valid[:, None, :].expand(-1, m, m)
            if bool(valid.all()) and self.causal is None:
                allow = None
            elif self.causal is not None:
                allow = allow & torch.ones(m, m, dtype=torch.bool, device=z.device).tril()
            if allow is not None:
                # A query whose keys are all padding would give NaN; letting it see itself keeps it finite.
                allow = allow | torch.eye(m, dtype=torch.bool, device=z.device)
            update = update + layer(across, allow).view(b, t, m, d).transpose(1, 2)
        if self.gated is not None:
            within = z.reshape(b * m, t, d)  # (B*m, T, d): one token sequence per slot
            valid = mask.reshape(b * m, t)
            if bool(valid.all()):
                allow = None  # no padding (the usual single-step case): SDPA's unmasked fast path
            else:
                allow = valid[:, None, :].expand(b * m, t, t) | torch.eye(t, dtype=torch.bool, device=z.device)
            update = update + self.gated(within, allow).view(b, m, t, d)
        return z + self.alpha * update

    @staticmethod
    def _prompt_positions(mask: torch.Tensor, shared: torch.Tensor) -> torch.Tensor | None:
        """(B, n) positions of each row's per-slot (prompt) tokens, when every row has the same n of them
        and the slots share one valid mask (the packed encoder's layout), else None."""
        if not bool((mask == mask[:, :1]).all()):
            return None
        own = mask[:, 0] & ~shared  # (B, T)
        counts = own.sum(1)
        if not bool((counts == counts[0]).all()) or int(counts[0]) == 0:
            return None
        return own.nonzero()[:, 1].view(own.shape[0], -1)

    def _packed_update(self, z: torch.Tensor, shared: torch.Tensor, prompt: torch.Tensor) -> torch.Tensor:
        """Ψ_c(z) + Ψ_g(z) -> (B, m, T, d) when the text rows are the same in every slot: each text row
        is projected once, and only the n prompt tokens of each slot are projected per slot."""
        b, m, t, d = z.shape
        n = prompt.shape[1]
        at = prompt[:, None, :, None].expand(b, m, n, d)
        z0, zp = z[:, 0], z.gather(2, at)  # the text rows (B, T, d); each slot's prompt rows (B, m, n, d)
        text: torch.Tensor | None = None  # (B, m, T, d), or (B, 1, T, d) when the same in every slot
        own = torch.zeros_like(zp)  # (B, m, n, d): the update of the prompt rows
        layer = self.causal if self.causal is not None else self.plain
        if layer is not None:
            # Across slots, identical inputs attend to identical values: out(v(norm(z))) at text rows.
            text = layer.uniform(z0)[:, None]
            causal = torch.ones(1, m, m, dtype=torch.bool, device=z.device).tril() if self.causal is not None else None
            across = layer(zp.transpose(1, 2).reshape(b * n, m, d), causal)  # every prompt row is valid
            own = own + across.view(b, n, m, d).transpose(1, 2)
        if self.gated is not None:
            gated_text, gated_own = self._gated_packed(z0, zp, shared, prompt)
            text = gated_text if text is None else text + gated_text
            own = own + gated_own
        return text.expand(b, m, t, d).scatter(2, at, own.to(text.dtype))  # one dtype under autocast

    def _gated_packed(self, z0: torch.Tensor, zp: torch.Tensor, shared: torch.Tensor,
                      prompt: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Ψ_g on the packed layout -> (update at every position as a text row (B, m, T, d), update of the
        prompt rows (B, m, n, d)); equal to the plain layer on every valid position.

        A text query's keys are the shared text (the same scores in every slot) plus its slot's n prompt
        tokens. So the text-to-text attention runs once per step, not m times, and is merged with each
        slot's text-to-prompt part through their log-sum-exps (a softmax over the union of two key sets);
        the prompt queries, which differ per slot, attend to both key sets directly. Padding rows get
        finite values that nothing reads (the decoder and the slot embeddings mask them).
        """
        layer = self.gated
        b, m, n, d = zp.shape
        t, h = z0.shape[1], layer.heads
        qkv0, gate0 = layer.project(z0)  # (B, T, 3d), (B, T, d)
        qkvp, gatep = layer.project(zp)  # (B, m, n, 3d), (B, m, n, d)
        q0, k0, v0 = qkv0.view(b, t, 3, h, d // h).permute(2, 0, 3, 1, 4)  # each (B, H, T, dh)
        qp, kp, vp = qkvp.view(b, m, n, 3, h, d // h).permute(3, 0, 1, 4, 2, 5)  # each (B, m, H, n, dh)
        scale = (d // h) ** -0.5
        not_text = ~shared[:, None, None, :]  # (B, 1, 1, T): keys a text-key score may not use
        s_tt = q0 @ k0.transpose(-1, -2) * scale  # (B, H, T, T); bf16 under autocast
        blocked = torch.finfo(s_tt.dtype).min
        s_tt = s_tt.masked_fill(not_text, blocked)
        lse_tt = torch.logsumexp(s_tt, -1)[:, None]  # (B, 1, H, T)
        o_tt = (torch.softmax(s_tt, -1) @ v0)[:, None]  # (B, 1, H, T, dh)
        s_tp = q0[:, None] @ kp.transpose(-1, -2) * scale  # (B, m, H, T, n)
        lse_tp = torch.logsumexp(s_tp, -1)  # (B, m, H, T)
        o_tp = torch.softmax(s_tp, -1) @ vp  # (B, m, H, T, dh)
        lse = torch.logaddexp(lse_tt, lse_tp)
        o = (lse_tt - lse).exp()[..., None] * o_tt + (lse_tp - lse).exp()[..., None] * o_tp
        s_pt = (qp @ k0[:, None].transpose(-1, -2) * scale).masked_fill(not_text[:, None], blocked)  # (B, m, H, n, T)
        w = torch.softmax(torch.cat([s_pt, qp @ kp.transpose(-1, -2) * scale], -1), -1)  # (B, m, H, n, T + n)
        o_p = w[..., :t] @ v0[:, None] + w[..., t:] @ vp  # (B, m, H, n, dh)
        text = layer.linear("out", o.permute(0, 1, 3, 2, 4).reshape(b, m, t, d)) * gate0[:, None]
        own = layer.linear("out", o_p.permute(0, 1, 3, 2, 4).reshape(b, m, n, d)) * gatep
        return text, own
