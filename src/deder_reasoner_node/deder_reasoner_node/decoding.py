"""A compact greedy decode loop for the T5 decoder over ``past_key_values``, with decoder prompts.

Why not ``generate()``: its per-step bookkeeping (logits processors, stopping criteria, cache checks)
costs more than a tiny decoder step on CPU, it computes the LM head over all prompt positions, and it
keeps finished rows in the batch. This loop prefills θ_Dec(i) + the start token once, computes the LM
head only on the last position, and drops rows as soon as they emit EOS (their encoder states and
cache rows are removed), so the batch shrinks to the rationales still being written.
"""

from __future__ import annotations

import torch
from deder_pretrained.packed_linear import train_linear
from transformers import DynamicCache, EncoderDecoderCache, T5ForConditionalGeneration


def _lm_logits(backbone: T5ForConditionalGeneration, hidden: torch.Tensor) -> torch.Tensor:
    """T5's LM head, including its rescaling of the decoder output when embeddings are tied."""
    if backbone.config.tie_word_embeddings:
        hidden = hidden * (backbone.config.d_model**-0.5)
    return train_linear(hidden, backbone.lm_head.weight, backbone.lm_head.bias)


@torch.no_grad()
def greedy_decode(
    backbone: T5ForConditionalGeneration,
    encoder_hidden: torch.Tensor,
    encoder_mask: torch.Tensor,
    decoder_prompt: torch.Tensor,
    max_new_tokens: int,
) -> list[list[int]]:
    """Greedy-decode one sequence per row; returns the token ids of each row without start/EOS.

    Args:
        encoder_hidden: (N, T, d) ẑ, the Ψ-refined encodings the decoder cross-attends to.
        encoder_mask: (N, T) 1 for valid encoder tokens.
        decoder_prompt: (N, P, d) θ_Dec of each row's slot (P may be 0).
        max_new_tokens: decoding budget per row.
    """
    cfg = backbone.config
    n = encoder_hidden.shape[0]
    embed = backbone.get_input_embeddings()
    start = embed(torch.full((n, 1), cfg.decoder_start_token_id, dtype=torch.long, device=encoder_hidden.device))
    inputs = torch.cat([decoder_prompt, start], dim=1)  # (N, P+1, d)
    cache = EncoderDecoderCache(DynamicCache(), DynamicCache())
    active = torch.arange(n, device=encoder_hidden.device)  # original row of each live batch entry
    enc_h, enc_m = encoder_hidden, encoder_mask
    outputs: list[list[int]] = [[] for _ in range(n)]
    for _ in range(max_new_tokens):
        hidden = backbone.decoder(
            inputs_embeds=inputs,
            encoder_hidden_states=enc_h,
            encoder_attention_mask=enc_m,
            cache=cache,
            use_cache=True,
        ).last_hidden_state[:, -1]  # (n_active, d): only the newest position feeds the LM head
        tokens = _lm_logits(backbone, hidden).argmax(-1)  # (n_active,)
        done = tokens == cfg.eos_token_id
        for row, token, finished in zip(active.tolist(), tokens.tolist(), done.tolist(), strict=True):
            if not finished:
                outputs[row].append(token)
        if bool(done.all()):
            break
        if bool(done.any()):
            keep = (~done).nonzero().squeeze(1)
            cache.batch_select_indices(keep)
            active, tokens, enc_h, enc_m = active[keep], tokens[keep], enc_h[keep], enc_m[keep]
        inputs = embed(tokens[:, None])  # (n_active, 1, d)
    return outputs
