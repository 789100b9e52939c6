"""Beam search for the GPT-2 planning-policy over ``past_key_values``, optionally grammar-constrained.

The prompt is prefilled once at batch 1 (LM head on the last position only), the cache is then
repeated for the beams and reordered each step. Scores follow transformers' defaults
(sum of log-probabilities / length, length_penalty 1.0) and the search stops once ``num_beams``
hypotheses have ended (``early_stopping=True``), which for 2–4 token plans is what buys the speed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from transformers import DynamicCache, GPT2LMHeadModel

from deder_planner_node import fast_gpt2
from deder_planner_node.plan_grammar import PlanTrie


def _mask_to_trie(logp: torch.Tensor, beams: list[tuple[int, ...]], trie: PlanTrie) -> torch.Tensor:
    """Set every token the grammar does not allow after each beam's prefix to -inf."""
    masked = torch.full_like(logp, float("-inf"))
    for row, prefix in enumerate(beams):
        allowed = trie.allowed(prefix)
        if allowed:
            idx = torch.tensor(allowed, device=logp.device)
            masked[row, idx] = logp[row, idx]
    return masked


@torch.no_grad()
def beam_search(
    model: GPT2LMHeadModel,
    prompt_ids: list[int],
    eos_id: int,
    num_beams: int,
    max_new_tokens: int,
    trie: PlanTrie | None = None,
) -> list[int]:
    """The best continuation of ``prompt_ids`` (token ids without EOS)."""
    return ranked_beam_search(model, prompt_ids, eos_id, num_beams, max_new_tokens, trie)[0]


@torch.no_grad()
def ranked_beam_search(
    model: GPT2LMHeadModel,
    prompt_ids: list[int],
    eos_id: int,
    num_beams: int,
    max_new_tokens: int,
    trie: PlanTrie | None = None,
    reject: Callable[[Sequence[int]], bool] | None = None,
) -> list[list[int]]:
    """The search's hypotheses, best first (the first is :func:`beam_search`'s answer).

    ``reject(ids)`` (optional) is asked of every beam before it may end: a rejected one cannot take
    EOS (a beam with no other continuation drops out), so the search goes on to the best hypotheses it
    accepts. The result is empty when the ``num_beams`` beams find none; a wider search may.
    """
    device = model.device
    fast = fast_gpt2.supports(model) and len(prompt_ids) + max_new_tokens <= model.config.n_positions
    if fast:
        decoder = fast_gpt2.BeamDecoder(model, prompt_ids, max_new_tokens)
        logits = decoder.first
    else:  # HF's modules (the reference the compact loop is tested against)
        cache = DynamicCache()
        logits = model(
            input_ids=torch.tensor([prompt_ids], device=device), cache=cache, use_cache=True, logits_to_keep=1
        ).logits[:, -1]
    logp = logits.float().log_softmax(-1)  # (1, V)
    beams: list[tuple[int, ...]] = [()]
    scores = torch.zeros(1, device=device)
    finished: list[tuple[float, tuple[int, ...]]] = []
    for step in range(max_new_tokens):
        if trie is not None:
            logp = _mask_to_trie(logp, beams, trie)
        if reject is not None:
            for row, prefix in enumerate(beams):
                if reject(prefix):
                    logp[row, eos_id] = float("-inf")
        total = (scores[:, None] + logp).view(-1)  # (k*V,)
        top = total.topk(min(2 * num_beams, total.numel()))
        vocab = logp.shape[-1]
        keep_rows, keep_tokens, keep_scores = [], [], []
        for rank, (score, flat) in enumerate(zip(top.values.tolist(), top.indices.tolist(), strict=True)):
            if score == float("-inf"):
                break
            row, token = divmod(flat, vocab)
            if token == eos_id:
                if rank < num_beams:  # as transformers: an EOS outside the top k does not end a beam
                    finished.append((score / (step + 1), beams[row]))
            elif len(keep_rows) < num_beams:
                keep_rows.append(row)
                keep_tokens.append(token)
                keep_scores.append(score)
            if len(keep_rows) == num_beams and len(finished) >= num_beams:
                break
        if len(finished) >= num_beams or not keep_rows:
            break
        beams = [(*beams[r], t) for r, t in zip(keep_rows, keep_tokens, strict=True)]
        scores = torch.tensor(keep_scores, device=device)
        if fast:
            logits = decoder.step(keep_rows, keep_tokens)
        else:
            if step == 0:
                cache.batch_repeat_interleave(len(keep_rows))  # all beams share the one prefilled prompt
            else:
                cache.reorder_cache(torch.tensor(keep_rows, device=device))
            logits = model(
                input_ids=torch.tensor(keep_tokens, device=device)[:, None], cache=cache, use_cache=True
            ).logits[:, -1]
        logp = logits.float().log_softmax(-1)  # (k, V)
    if len(finished) < num_beams:
        # Budget spent: live beams compete with the finished ones, length-normalised, as generate() does.
        finished.extend((s / max(1, len(b)), b) for s, b in zip(scores.tolist(), beams, strict=True)
                        if reject is None or not reject(b))
    ranked = sorted(finished, key=lambda f: f[0], reverse=True)  # stable: ties keep finishing order
    return [list(ids) for _, ids in ranked]
