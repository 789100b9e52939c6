"""A compact GPT-2 forward for Φ_P's beam search: HF's weights and arithmetic, fewer tensor ops.

On the tiny planner one HF ``GPT2Model`` call is mostly dispatch: module calls, mask construction and
``DynamicCache`` bookkeeping around a few small matmuls. ``BeamDecoder`` runs the same computation
(learned positions, pre-norm blocks, causal self-attention with GPT-2's scaling, the MLP with the
config's activation, the final norm, the LM head on the last position) on plain tensors, with the
beams' keys and values in one preallocated buffer per layer that is reordered by index each step.
``beam_search`` falls back to HF's modules for a config this loop does not reproduce (cross-attention,
the upcast-and-reorder attention), for a model in training mode (dropout) and past the model's positions.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from transformers import GPT2LMHeadModel


def supports(model: GPT2LMHeadModel) -> bool:
    """Whether :class:`BeamDecoder` computes exactly what ``model`` computes at inference."""
    cfg = model.config
    return (
        isinstance(model, GPT2LMHeadModel)
        and not getattr(cfg, "add_cross_attention", False)
        and not getattr(cfg, "reorder_and_upcast_attn", False)
        and not model.training
    )


class BeamDecoder:
    """GPT-2 over one prompt, then over a batch of beams that grow by one token per step."""

    @torch.inference_mode()
    def __init__(self, model: GPT2LMHeadModel, prompt_ids: list[int], max_new_tokens: int) -> None:
        self.model = model
        body = model.transformer
        cfg = model.config
        self.heads = cfg.n_head
        self.dk = cfg.n_embd // cfg.n_head
        self.eps = cfg.layer_norm_epsilon
        self.total = len(prompt_ids) + max_new_tokens
        if self.total > cfg.n_positions:
            raise ValueError(f"BeamDecoder: {self.total} positions exceed the model's {cfg.n_positions}")
        if not supports(model):
            raise ValueError("BeamDecoder: this GPT-2 config needs HF's modules (cross-attention or upcast attention)")
        self.blocks = body.h
        device = body.wte.weight.device
        self.device = device
        self.cache = [
            torch.empty(2, 1, self.heads, self.total, self.dk, device=device, dtype=body.wte.weight.dtype)
            for _ in self.blocks
        ]  # fmt: skip
        ids = torch.tensor(prompt_ids, device=device)
        self.length = 0
        self.first = self._run(body.wte(ids)[None] + body.wpe(torch.arange(len(prompt_ids), device=device))[None])

    def _run(self, x: torch.Tensor) -> torch.Tensor:
        """Positions [length, length + q) of every beam through the model -> last-position logits."""
        n, q_len, d = x.shape
        start, end = self.length, self.length + q_len
        x = x.reshape(n * q_len, d)
        for i, block in enumerate(self.blocks):
            att, mlp = block.attn, block.mlp
            h = F.layer_norm(x, (d,), block.ln_1.weight, block.ln_1.bias, self.eps)
            qkv = torch.addmm(att.c_attn.bias, h, att.c_attn.weight).view(n, q_len, 3, self.heads, self.dk)
            self.cache[i][:, :, :, start:end] = qkv[:, :, 1:].permute(2, 0, 3, 1, 4)
            o = F.scaled_dot_product_attention(
                qkv[:, :, 0].transpose(1, 2), self.cache[i][0, :, :, :end], self.cache[i][1, :, :, :end],
                is_causal=start == 0 and q_len > 1, scale=att.scaling,
            )  # fmt: skip  # a single new position attends to every earlier one: no mask
            x = torch.addmm(x, o.transpose(1, 2).reshape(n * q_len, d), att.c_proj.weight).add_(att.c_proj.bias)
            h = F.layer_norm(x, (d,), block.ln_2.weight, block.ln_2.bias, self.eps)
            h = mlp.act(torch.addmm(mlp.c_fc.bias, h, mlp.c_fc.weight))
            x = torch.addmm(x, h, mlp.c_proj.weight).add_(mlp.c_proj.bias)
        self.length = end
        last = x.view(n, q_len, d)[:, -1]
        ln_f = self.model.transformer.ln_f
        last = F.layer_norm(last, (d,), ln_f.weight, ln_f.bias, self.eps)
        head = self.model.lm_head
        return F.linear(last, head.weight, head.bias)

    @torch.inference_mode()
    def step(self, rows: list[int], tokens: list[int]) -> torch.Tensor:
        """Beams continued: beam j is ``rows[j]``'s of the last call (or of the prompt) plus ``tokens[j]``
        -> (k, V) logits of their next token."""
        index = torch.tensor(rows, device=self.device)
        self.cache = [b[:, index] for b in self.cache]
        body = self.model.transformer
        ids = torch.tensor(tokens, device=self.device)
        position = torch.full((len(tokens),), self.length, device=self.device)
        return self._run((body.wte(ids) + body.wpe(position))[:, None])
