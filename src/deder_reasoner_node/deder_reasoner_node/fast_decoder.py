"""A compact T5 decoder for greedy inference and teacher forcing: HF's weights, fewer tensor ops.

On the tiny model one HF ``T5Stack`` decoder step is mostly overhead, not arithmetic: per-call mask
construction, cache bookkeeping and module dispatch (figures: docs/RESULTS.md, "Where the figures left
the docstrings"). This loop runs the same
computation (RMS norm, self-attention with T5's relative position bias, cross-attention, feed-forward,
tied LM head with its d^-0.5 rescale) on preallocated key/value buffers: the relative-position bias and
causal mask are built once per call, the cross-attention keys/values once per call, and rows that emit
EOS leave the batch. ``decoding.greedy_decode`` (HF modules) is the reference it is tested against.

``teacher_forced_layers`` is the same computation over whole target sequences (Φ_R's L_Rtn): one
causal pass with autograd instead of HF's ``T5Stack`` call, which builds its masks and cache objects per
call and runs the norm as five elementwise ops (figures: docs/RESULTS.md). It has no dropout, like
``packed_encoder.t5_encoder_layers``, so Φ_R falls back to HF's stack for a backbone whose config
asks for dropout in training (pretrained t5-small).
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F
from deder_pretrained.packed_linear import Packed, linear, linear_add, pack, train_linear
from transformers import T5ForConditionalGeneration


def _heads(x: torch.Tensor, heads: int) -> torch.Tensor:
    """(N, S, H*dk) -> (N, H, S, dk)."""
    n, s, _ = x.shape
    return x.view(n, s, heads, -1).transpose(1, 2)


def _norm(ln: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
    """T5LayerNorm (RMS norm without mean or bias) as one kernel."""
    return F.rms_norm(x, (x.shape[-1],), ln.weight, ln.variance_epsilon)


def teacher_forced_layers(
    backbone: T5ForConditionalGeneration, inputs: torch.Tensor, encoder_hidden: torch.Tensor,
    encoder_mask: torch.Tensor,
) -> torch.Tensor:  # fmt: skip
    """T5's decoder blocks + final norm on ``inputs`` (N, S, d), causal, cross-attending to
    ``encoder_hidden`` (N, T, d) where ``encoder_mask`` (N, T) is true: HF's ``backbone.decoder(...)
    .last_hidden_state`` without dropout, differentiable."""
    cfg = backbone.config
    blocks = backbone.decoder.block
    heads = cfg.num_heads
    n, s, _ = inputs.shape
    dtype = inputs.dtype
    neg = torch.finfo(dtype).min
    self_attn0 = blocks[0].layer[0].SelfAttention
    bias = self_attn0.compute_bias(s, s, device=inputs.device).to(dtype)  # (1, H, S, S), learned
    bias = bias + torch.full((s, s), neg, device=inputs.device, dtype=dtype).triu(1)
    cross_bias = torch.zeros(encoder_mask.shape, dtype=dtype, device=inputs.device).masked_fill(
        ~encoder_mask.bool(), neg)[:, None, None, :]  # (N, 1, 1, T)
    scaling = float(getattr(self_attn0, "scaling", 1.0) or 1.0)
    x = inputs
    lin = train_linear  # F.linear through oneDNN in both directions where it is enabled (packed_linear)
    for block in blocks:
        sa, ca, ff = block.layer[0], block.layer[1], block.layer[2]
        att = sa.SelfAttention
        h = _norm(sa.layer_norm, x)
        o = F.scaled_dot_product_attention(
            _heads(lin(h, att.q.weight), heads), _heads(lin(h, att.k.weight), heads), _heads(lin(h, att.v.weight), heads),
            attn_mask=bias, scale=scaling,
        )  # fmt: skip
        x = x + lin(o.transpose(1, 2).reshape(n, s, -1), att.o.weight)
        att = ca.EncDecAttention
        o = F.scaled_dot_product_attention(
            _heads(lin(_norm(ca.layer_norm, x), att.q.weight), heads), _heads(lin(encoder_hidden, att.k.weight), heads),
            _heads(lin(encoder_hidden, att.v.weight), heads), attn_mask=cross_bias, scale=scaling,
        )  # fmt: skip
        x = x + lin(o.transpose(1, 2).reshape(n, s, -1), att.o.weight)
        dense = ff.DenseReluDense
        h = _norm(ff.layer_norm, x)
        x = x + (lin(dense.act(lin(h, dense.wi.weight)), dense.wo.weight) if hasattr(dense, "wi") else dense(h))
    return _norm(backbone.decoder.final_layer_norm, x)


class _BlockWeights(NamedTuple):
    """One decoder block's matrices, packed once per model (``packed_linear``): the loop then runs one
    matmul call per projection on plain tensors instead of dispatching through ``nn.Module``."""

    self_norm: tuple[torch.Tensor, float]
    qkv: Packed  # (3 * inner, d): q, k, v stacked, one matmul
    self_out: Packed
    cross_norm: tuple[torch.Tensor, float]
    cross_q: Packed
    cross_kv: Packed  # (2 * inner, d): the cross-attention keys and values of the encoding, one matmul
    cross_out: Packed
    ff_norm: tuple[torch.Tensor, float]
    ff_in: Packed | None  # T5DenseActDense's wi and wo; None for another variant (gated), run by its module
    ff_out: Packed | None
    ff: torch.nn.Module


def _block_weights(backbone: T5ForConditionalGeneration, i: int) -> _BlockWeights:
    block = backbone.decoder.block[i]
    sa, ca, ff = block.layer[0], block.layer[1], block.layer[2]
    att, cross, dense = sa.SelfAttention, ca.EncDecAttention, ff.DenseReluDense
    norm = lambda ln: (ln.weight, ln.variance_epsilon)  # noqa: E731
    plain = hasattr(dense, "wi")
    return _BlockWeights(
        norm(sa.layer_norm), pack(backbone, f"dec{i}.qkv", att.q.weight, att.k.weight, att.v.weight),
        pack(backbone, f"dec{i}.o", att.o.weight), norm(ca.layer_norm), pack(backbone, f"dec{i}.cq", cross.q.weight),
        pack(backbone, f"dec{i}.ckv", cross.k.weight, cross.v.weight), pack(backbone, f"dec{i}.co", cross.o.weight),
        norm(ff.layer_norm), pack(backbone, f"dec{i}.wi", dense.wi.weight) if plain else None,
        pack(backbone, f"dec{i}.wo", dense.wo.weight) if plain else None, dense,
    )  # fmt: skip


@torch.inference_mode()
def fast_greedy_decode(
    backbone: T5ForConditionalGeneration,
    encoder_hidden: torch.Tensor,
    encoder_mask: torch.Tensor,
    decoder_prompt: torch.Tensor,
    max_new_tokens: int,
) -> list[list[int]]:
    """Same contract and result as decoding.greedy_decode: token ids per row, without start/EOS.

    Cross-attention runs as two batched matmuls over (row, head) pairs on keys stored transposed once
    per call, which on CPU beats ``scaled_dot_product_attention`` for a single query over the whole
    encoding; inference mode spares every op autograd's version bookkeeping.
    """
    cfg = backbone.config
    blocks = backbone.decoder.block
    heads = cfg.num_heads
    n, p = encoder_hidden.shape[0], decoder_prompt.shape[1]
    t_enc = encoder_hidden.shape[1]
    total = p + 1 + max_new_tokens
    device, dtype = encoder_hidden.device, encoder_hidden.dtype
    neg = torch.finfo(dtype).min
    self_attn0 = blocks[0].layer[0].SelfAttention
    # (1, H, S, S): relative position bias of the whole budget plus the causal mask, built once.
    bias = self_attn0.compute_bias(total, total, device=device)
    bias = bias + torch.full((total, total), neg, device=device, dtype=dtype).triu(1)
    weights = [_block_weights(backbone, i) for i in range(len(blocks))]
    inner = weights[0].cross_q.dense.shape[0]
    dk = inner // heads
    # Per (row, head): the additive encoder mask (n*H, 1, T), keys transposed (n*H, dk, T), values (n*H, T, dk).
    cross_bias = torch.where(encoder_mask.bool(), 0.0, neg).to(dtype)[:, None, None, :].expand(n, heads, 1, t_enc)
    cross_bias = cross_bias.reshape(n * heads, 1, t_enc)
    cross_kt, cross_v = [], []
    for w in weights:
        k, v = linear(encoder_hidden, w.cross_kv).split(inner, dim=-1)
        cross_kt.append(k.view(n, t_enc, heads, dk).permute(0, 2, 3, 1).reshape(n * heads, dk, t_enc))
        cross_v.append(v.view(n, t_enc, heads, dk).transpose(1, 2).reshape(n * heads, t_enc, dk))
    kv_cache = [torch.empty(2, n, heads, total, dk, device=device, dtype=dtype) for _ in blocks]  # self k, v
    scaling = float(getattr(self_attn0, "scaling", 1.0) or 1.0)
    embed = backbone.get_input_embeddings()
    final_norm = backbone.decoder.final_layer_norm

    def run(x: torch.Tensor, start: int) -> torch.Tensor:
        """Positions [start, start + q) of every live row through the decoder -> (N, q, d)."""
        n_live, q_len = x.shape[0], x.shape[1]
        end = start + q_len
        x = x.reshape(n_live * q_len, -1)  # rows are (row, position); residual adds fused into addmm
        for i, w in enumerate(weights):
            qkv = linear(F.rms_norm(x, (x.shape[-1],), *w.self_norm), w.qkv).view(n_live, q_len, 3, heads, dk)
            kv_cache[i][:, :, :, start:end] = qkv[:, :, 1:].permute(2, 0, 3, 1, 4)  # k and v in one copy
            o = F.scaled_dot_product_attention(
                qkv[:, :, 0].transpose(1, 2), kv_cache[i][0, :, :, :end], kv_cache[i][1, :, :, :end],
                attn_mask=bias[:, :, start:end, :end], scale=scaling,
            )  # fmt: skip
            x = linear_add(x, o.transpose(1, 2).reshape(n_live * q_len, inner), w.self_out)
            q = linear(F.rms_norm(x, (x.shape[-1],), *w.cross_norm), w.cross_q).view(n_live, q_len, heads, dk)
            q = q.transpose(1, 2).reshape(n_live * heads, q_len, dk)
            scores = torch.baddbmm(cross_bias, q, cross_kt[i], alpha=scaling)  # (n*H, q, T)
            o = torch.bmm(torch.softmax(scores, dim=-1), cross_v[i]).view(n_live, heads, q_len, dk)
            x = linear_add(x, o.transpose(1, 2).reshape(n_live * q_len, inner), w.cross_out)
            h = F.rms_norm(x, (x.shape[-1],), *w.ff_norm)
            x = linear_add(x, w.ff.act(linear(h, w.ff_in)), w.ff_out) if w.ff_in is not None else x + w.ff(h)
        last = x.view(n_live, q_len, -1)[:, -1]
        return F.rms_norm(last, (x.shape[-1],), final_norm.weight, final_norm.variance_epsilon)

    head = pack(backbone, "lm_head", backbone.lm_head.weight)
    head_bias = backbone.lm_head.bias

    def logits(hidden: torch.Tensor) -> torch.Tensor:
        if cfg.tie_word_embeddings:
            hidden = hidden * (cfg.d_model**-0.5)
        out = linear(hidden, head)
        return out if head_bias is None else out + head_bias

    start_ids = torch.full((n, 1), cfg.decoder_start_token_id, dtype=torch.long, device=device)
    hidden = run(torch.cat([decoder_prompt, embed(start_ids)], dim=1), 0)  # prefill θ_Dec + <start>
    position = p + 1
    active = list(range(n))
    outputs: list[list[int]] = [[] for _ in range(n)]
    eos = cfg.eos_token_id
    for step in range(max_new_tokens):
        tokens = logits(hidden).argmax(-1)  # (n_active,)
        values = tokens.tolist()  # one read of the step's tokens; EOS is found in Python
        keep = [j for j, token in enumerate(values) if token != eos]
        for j in keep:
            outputs[active[j]].append(values[j])
        if not keep or step + 1 == max_new_tokens:
            break
        if len(keep) < len(active):  # finished rows leave the batch: their buffers are dropped
            rows = torch.tensor(keep, device=device)
            per_head = (rows[:, None] * heads + torch.arange(heads, device=device)).flatten()
            active = [active[j] for j in keep]
            tokens = tokens[rows]
            cross_bias = cross_bias[per_head]
            kv_cache = [b[:, rows] for b in kv_cache]
            for buffers in (cross_kt, cross_v):
                buffers[:] = [b[per_head] for b in buffers]
        hidden = run(embed(tokens[:, None]), position)
        position += 1
    return outputs
