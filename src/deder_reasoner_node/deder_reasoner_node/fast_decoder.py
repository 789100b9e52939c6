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

import torch
import torch.nn.functional as F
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
    for block in blocks:
        sa, ca, ff = block.layer[0], block.layer[1], block.layer[2]
        att = sa.SelfAttention
        h = _norm(sa.layer_norm, x)
        o = F.scaled_dot_product_attention(
            _heads(att.q(h), heads), _heads(att.k(h), heads), _heads(att.v(h), heads), attn_mask=bias, scale=scaling
        )  # fmt: skip
        x = x + att.o(o.transpose(1, 2).reshape(n, s, -1))
        att = ca.EncDecAttention
        o = F.scaled_dot_product_attention(
            _heads(att.q(_norm(ca.layer_norm, x)), heads), _heads(att.k(encoder_hidden), heads),
            _heads(att.v(encoder_hidden), heads), attn_mask=cross_bias, scale=scaling,
        )  # fmt: skip
        x = x + att.o(o.transpose(1, 2).reshape(n, s, -1))
        dense = ff.DenseReluDense
        h = _norm(ff.layer_norm, x)
        x = x + (dense.wo(dense.act(dense.wi(h))) if hasattr(dense, "wi") else dense(h))
    return _norm(backbone.decoder.final_layer_norm, x)


@torch.no_grad()
def fast_greedy_decode(
    backbone: T5ForConditionalGeneration,
    encoder_hidden: torch.Tensor,
    encoder_mask: torch.Tensor,
    decoder_prompt: torch.Tensor,
    max_new_tokens: int,
) -> list[list[int]]:
    """Same contract and result as decoding.greedy_decode: token ids per row, without start/EOS."""
    cfg = backbone.config
    blocks = backbone.decoder.block
    heads = cfg.num_heads
    n, p = encoder_hidden.shape[0], decoder_prompt.shape[1]
    total = p + 1 + max_new_tokens
    device, dtype = encoder_hidden.device, encoder_hidden.dtype
    neg = torch.finfo(dtype).min
    self_attn0 = blocks[0].layer[0].SelfAttention
    # (1, H, S, S): relative position bias of the whole budget plus the causal mask, built once.
    bias = self_attn0.compute_bias(total, total, device=device)
    bias = bias + torch.full((total, total), neg, device=device, dtype=dtype).triu(1)
    cross_bias = torch.where(encoder_mask.bool(), 0.0, neg).to(dtype)[:, None, None, :]  # (N, 1, 1, T)
    cross_k = [_heads(b.layer[1].EncDecAttention.k(encoder_hidden), heads) for b in blocks]  # (N, H, T, dk)
    cross_v = [_heads(b.layer[1].EncDecAttention.v(encoder_hidden), heads) for b in blocks]
    dk = cross_k[0].shape[-1]
    self_k = [torch.empty(n, heads, total, dk, device=device, dtype=dtype) for _ in blocks]
    self_v = [torch.empty(n, heads, total, dk, device=device, dtype=dtype) for _ in blocks]
    scaling = float(getattr(self_attn0, "scaling", 1.0) or 1.0)
    embed = backbone.get_input_embeddings()

    # Fewer ops per step, same arithmetic: one fused q/k/v matmul and one rms_norm kernel per norm
    # (T5LayerNorm is five elementwise ops). Weights are concatenated once per call.
    qkv = [torch.cat([b.layer[0].SelfAttention.q.weight, b.layer[0].SelfAttention.k.weight,
                      b.layer[0].SelfAttention.v.weight]) for b in blocks]  # fmt: skip
    inner = heads * dk

    def run(x: torch.Tensor, start: int) -> torch.Tensor:
        """Positions [start, start + q) of every live row through the decoder -> (N, q, d)."""
        n_live, q_len = x.shape[0], x.shape[1]
        end = start + q_len
        for i, block in enumerate(blocks):
            sa, ca, ff = block.layer[0], block.layer[1], block.layer[2]
            q, k, v = F.linear(_norm(sa.layer_norm, x), qkv[i]).split(inner, dim=-1)
            self_k[i][:, :, start:end] = _heads(k, heads)
            self_v[i][:, :, start:end] = _heads(v, heads)
            o = F.scaled_dot_product_attention(
                _heads(q, heads), self_k[i][:, :, :end], self_v[i][:, :, :end],
                attn_mask=bias[:, :, start:end, :end], scale=scaling,
            )  # fmt: skip
            x = x + sa.SelfAttention.o(o.transpose(1, 2).reshape(n_live, q_len, inner))
            att = ca.EncDecAttention
            o = F.scaled_dot_product_attention(
                _heads(att.q(_norm(ca.layer_norm, x)), heads), cross_k[i], cross_v[i], attn_mask=cross_bias, scale=scaling
            )
            x = x + att.o(o.transpose(1, 2).reshape(n_live, q_len, inner))
            dense = ff.DenseReluDense
            h = _norm(ff.layer_norm, x)
            x = x + (dense.wo(dense.act(dense.wi(h))) if hasattr(dense, "wi") else dense(h))
        return _norm(backbone.decoder.final_layer_norm, x[:, -1])

    def logits(hidden: torch.Tensor) -> torch.Tensor:
        if cfg.tie_word_embeddings:
            hidden = hidden * (cfg.d_model**-0.5)
        return backbone.lm_head(hidden)

    start_ids = torch.full((n, 1), cfg.decoder_start_token_id, dtype=torch.long, device=device)
    hidden = run(torch.cat([decoder_prompt, embed(start_ids)], dim=1), 0)  # prefill θ_Dec + <start>
    position = p + 1
    active = list(range(n))
    outputs: list[list[int]] = [[] for _ in range(n)]
    for step in range(max_new_tokens):
        tokens = logits(hidden).argmax(-1)  # (n_active,)
        done = tokens == cfg.eos_token_id
        for row, token, finished in zip(active, tokens.tolist(), done.tolist(), strict=True):
            if not finished:
                outputs[row].append(token)
        if bool(done.all()) or step + 1 == max_new_tokens:
            break
        if bool(done.any()):  # finished rows leave the batch: their buffers are dropped
            keep = (~done).nonzero().squeeze(1)
            active = [active[j] for j in keep.tolist()]
            tokens, cross_bias = tokens[keep], cross_bias[keep]
            for buffers in (self_k, self_v, cross_k, cross_v):
                buffers[:] = [b[keep] for b in buffers]
        hidden = run(embed(tokens[:, None]), position)
        position += 1
    return outputs
