"""A compact GPT-2 forward for Φ_P's beam search: HF's weights and arithmetic, fewer tensor ops.

On the tiny planner one HF ``GPT2Model`` call is mostly dispatch: module calls, mask construction and
``DynamicCache`` bookkeeping around a few small matmuls. ``BeamDecoder`` runs the same computation
(learned positions, pre-norm blocks, causal self-attention with GPT-2's scaling, the MLP with the
config's activation, the final norm, the LM head on the last position) on plain tensors, with the
beams' keys and values in one preallocated buffer per layer that is reordered by index each step.
``beam_search`` falls back to HF's modules for a config this loop does not reproduce (cross-attention,
the upcast-and-reorder attention), for a model in training mode (dropout) and past the model's positions.

``teacher_forced_logits`` is the same computation over whole right-padded sequences for L_Plan: one causal
pass whose matmuls go through ``packed_linear.train_linear`` (oneDNN in both directions), instead of
HF's ``GPT2LMHeadModel`` call with its mask construction; for a model with dropout Φ_P uses HF's.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from deder_pretrained.packed_linear import Packed, linear, linear_add, pack, train_linear
from transformers import GPT2LMHeadModel
from transformers.activations import NewGELUActivation


def supports(model: GPT2LMHeadModel) -> bool:
    """Whether :class:`BeamDecoder` computes exactly what ``model`` computes at inference."""
    return supports_config(model) and not model.training


def trains_exactly(model: GPT2LMHeadModel) -> bool:
    """Whether :func:`teacher_forced_logits` computes what ``model`` computes, in training too (no dropout)."""
    cfg = model.config
    return supports_config(model) and all(getattr(cfg, k, 0.0) == 0.0 for k in ("resid_pdrop", "embd_pdrop", "attn_pdrop"))


def supports_config(model: GPT2LMHeadModel) -> bool:
    """The config half of :func:`supports`: the blocks this module reproduces."""
    cfg = model.config
    return (isinstance(model, GPT2LMHeadModel) and not getattr(cfg, "add_cross_attention", False)
            and not getattr(cfg, "reorder_and_upcast_attn", False))


def _activation(act: torch.nn.Module):
    """The MLP's activation; GPT-2's ``gelu_new`` as one kernel (``F.gelu``'s tanh form is the same formula;
    HF's module spells it as seven elementwise ops)."""
    if isinstance(act, NewGELUActivation):
        return lambda x: F.gelu(x, approximate="tanh")
    return act


def teacher_forced_logits(model: GPT2LMHeadModel, ids: torch.Tensor) -> torch.Tensor:
    """Next-token logits (N, S, V) of right-padded ``ids`` (N, S), differentiable: HF's ``model(ids,
    attention_mask).logits`` at every real position (with right padding a real token never sees a pad one
    under the causal mask, so the mask adds nothing there)."""
    body, cfg = model.transformer, model.config
    n, s = ids.shape
    heads, eps = cfg.n_head, cfg.layer_norm_epsilon
    x = body.wte(ids) + body.wpe(torch.arange(s, device=ids.device))[None]
    d = x.shape[-1]
    conv = lambda c, h: train_linear(h, c.weight.t(), c.bias)  # noqa: E731  # Conv1D: (in, out) weights
    for block in body.h:
        att, mlp = block.attn, block.mlp
        qkv = conv(att.c_attn, F.layer_norm(x, (d,), block.ln_1.weight, block.ln_1.bias, eps))
        q, k, v = qkv.view(n, s, 3, heads, d // heads).permute(2, 0, 3, 1, 4)
        o = F.scaled_dot_product_attention(q, k, v, is_causal=True, scale=att.scaling)
        x = x + conv(att.c_proj, o.transpose(1, 2).reshape(n, s, d))
        h = F.layer_norm(x, (d,), block.ln_2.weight, block.ln_2.bias, eps)
        x = x + conv(mlp.c_proj, _activation(mlp.act)(conv(mlp.c_fc, h)))
    x = F.layer_norm(x, (d,), body.ln_f.weight, body.ln_f.bias, eps)
    return train_linear(x, model.lm_head.weight, model.lm_head.bias)


class _BlockWeights(NamedTuple):
    """One block's tensors, its matrices packed once per model (``packed_linear``; Conv1D stores (in, out))."""

    ln_1: tuple[torch.Tensor, torch.Tensor]
    qkv: Packed
    attn_out: Packed
    ln_2: tuple[torch.Tensor, torch.Tensor]
    fc: Packed
    fc_out: Packed
    act: object  # the MLP's activation (a callable)
    scaling: float


def _block_weights(model: GPT2LMHeadModel, i: int) -> _BlockWeights:
    block = model.transformer.h[i]
    att, mlp = block.attn, block.mlp
    conv = lambda name, c: pack(model, f"h{i}.{name}", c.weight, bias=c.bias, transposed=True)  # noqa: E731
    return _BlockWeights(
        (block.ln_1.weight, block.ln_1.bias), conv("c_attn", att.c_attn), conv("attn_proj", att.c_proj),
        (block.ln_2.weight, block.ln_2.bias), conv("c_fc", mlp.c_fc), conv("mlp_proj", mlp.c_proj), _activation(mlp.act),
        att.scaling,
    )  # fmt: skip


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
        self.weights = [_block_weights(model, i) for i in range(len(body.h))]
        self.ln_f = (body.ln_f.weight, body.ln_f.bias)
        self.head = pack(model, "lm_head", model.lm_head.weight, bias=model.lm_head.bias)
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
        for i, w in enumerate(self.weights):
            h = F.layer_norm(x, (d,), *w.ln_1, self.eps)
            qkv = linear(h, w.qkv).view(n, q_len, 3, self.heads, self.dk)
            self.cache[i][:, :, :, start:end] = qkv[:, :, 1:].permute(2, 0, 3, 1, 4)
            o = F.scaled_dot_product_attention(
                qkv[:, :, 0].transpose(1, 2), self.cache[i][0, :, :, :end], self.cache[i][1, :, :, :end],
                is_causal=start == 0 and q_len > 1, scale=w.scaling,
            )  # fmt: skip  # a single new position attends to every earlier one: no mask
            x = linear_add(x, o.transpose(1, 2).reshape(n * q_len, d), w.attn_out)
            h = F.layer_norm(x, (d,), *w.ln_2, self.eps)
            x = linear_add(x, w.act(linear(h, w.fc)), w.fc_out)
        self.length = end
        last = x.view(n, q_len, d)[:, -1]
        last = F.layer_norm(last, (d,), *self.ln_f, self.eps)
        return linear(last, self.head)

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
