"""Copy pretraining of a from-scratch T5 backbone on Φ_R's own input texts.

The paper starts Φ_R from pretrained t5-small, which already knows how to carry tokens from its input to
its output. The ``tiny`` preset (and ``paper`` without local weights) starts from random weights, and the
rationales mostly restate what the knowledge graph says (``Agent At CounterTop``, the goal, the target
object), so a randomly initialised student spends most of its distillation budget learning to copy at
all. This stage gives it that skill first, cheaply and without any label: the plain backbone (no prompt
pools, no Ψ, one sequence per step instead of m) learns to reproduce a random window of its encoder
input. Reproducing a window token by token is the "find the previous token in the input, emit the one
after it" behaviour that copying a fact out of the graph needs. Only the task + subgraph texts of D_Rtn
are used (what the student reads at run time), never a rationale or a plan.
"""

from __future__ import annotations

import random
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from deder_pretrained.likelihood import IGNORE_INDEX
from deder_reasoner_node.decoding import _lm_logits
from deder_reasoner_node.fast_decoder import teacher_forced_layers
from deder_reasoner_node.packed_encoder import t5_encoder_layers
from tqdm.auto import tqdm
from transformers import PreTrainedTokenizerFast, T5ForConditionalGeneration

from deder_training.learning.workers import Workers, autocast, optimizer_step


def copy_example(ids: Sequence[int], rng: random.Random, max_target: int) -> tuple[list[int], list[int]]:
    """(encoder ids, target ids): the text itself and a window of it, from its start half of the time
    (a deterministic target) or from a random token (what copying mid-text needs)."""
    ids = list(ids)
    start = 0 if rng.random() < 0.5 or len(ids) <= 1 else rng.randrange(len(ids) - 1)
    length = rng.randint(min(4, max_target), max_target)
    return ids, ids[start : start + length]


def copy_batch(
    token_lists: Sequence[Sequence[int]], rng: random.Random, max_target: int, pad: int, eos: int, start_id: int
) -> dict[str, torch.Tensor]:  # fmt: skip
    """Padded encoder ids/mask, teacher-forced decoder ids and labels (-100 on padding)."""
    pairs = [copy_example(t, rng, max_target) for t in token_lists]
    enc_len = max(len(x) for x, _ in pairs)
    dec_len = max(len(y) for _, y in pairs) + 1
    input_ids = torch.full((len(pairs), enc_len), pad, dtype=torch.long)
    labels = torch.full((len(pairs), dec_len), IGNORE_INDEX, dtype=torch.long)
    decoder_ids = torch.full((len(pairs), dec_len), pad, dtype=torch.long)
    for row, (x, y) in enumerate(pairs):
        target = [*y, eos]
        input_ids[row, : len(x)] = torch.tensor(x)
        labels[row, : len(target)] = torch.tensor(target)
        decoder_ids[row, : len(target)] = torch.tensor([start_id, *target[:-1]])
    return {"input_ids": input_ids, "attention_mask": (input_ids != pad).long() | (torch.arange(enc_len) == 0).long(),
            "decoder_input_ids": decoder_ids, "labels": labels}


def copy_logits(backbone: T5ForConditionalGeneration, batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """``backbone(**batch).logits`` (N, S_dec, V), through Φ_R's compact encoder and teacher-forced decoder
    (oneDNN matmuls, no per-call mask and cache objects) where they reproduce HF's stack: a backbone
    without dropout. Decoder rows are right-padded, so the causal mask alone gives HF's real positions."""
    inputs = {k: v for k, v in batch.items() if k != "labels"}
    if backbone.config.dropout_rate > 0:
        return backbone(**inputs).logits
    mask = batch["attention_mask"].bool()
    embed = backbone.get_input_embeddings()
    s = mask.shape[1]
    bias = backbone.encoder.block[0].layer[0].SelfAttention.compute_bias(s, s, device=mask.device)  # (1, H, S, S)
    bias = bias + torch.zeros(mask.shape, dtype=bias.dtype, device=mask.device).masked_fill(
        ~mask, torch.finfo(bias.dtype).min)[:, None, None, :]  # padded keys masked out
    z = t5_encoder_layers(backbone, embed(batch["input_ids"]), bias)
    return _lm_logits(backbone, teacher_forced_layers(backbone, embed(batch["decoder_input_ids"]), z, mask))


def pretrain_copy(
    backbone: T5ForConditionalGeneration, tokenizer: PreTrainedTokenizerFast, texts: Sequence[str],
    steps: int, batch_size: int = 32, lr: float = 1e-3, seed: int = 0, max_input_tokens: int = 192,
    max_target: int = 24, progress: bool = True, team: Workers | None = None, grad_accum: int = 1,
    precision: str = "no",
) -> list[float]:  # fmt: skip
    """Train ``backbone`` in place to copy windows of ``texts``; returns the loss of every step.

    Deterministic for a given seed: the batches come from ``Random(seed)``. With data-parallel workers
    (``team``) or ``grad_accum`` > 1 every part computes its rows' share of the batch's token-mean loss
    (summed cross-entropy over the batch's target-token count) and the gradients are summed, so the
    update is the one-process one.
    """
    if steps <= 0 or not texts:
        return []
    team = team or Workers()
    ids = [x[:max_input_tokens] or [tokenizer.unk_token_id] for x in tokenizer(list(texts), add_special_tokens=False)["input_ids"]]
    rng = random.Random(seed)
    team.broadcast_parameters(backbone)
    optimizer = torch.optim.AdamW(backbone.parameters(), lr=lr)
    scaler = torch.amp.GradScaler(backbone.device.type, enabled=precision == "fp16")
    warmup = max(1, steps // 20)
    start_id = backbone.config.decoder_start_token_id
    parts = team.world * grad_accum
    losses: list[float] = []
    was_training = backbone.training
    backbone.train()
    bar = tqdm(range(steps), desc="Φ_R copy pretraining", disable=not progress)
    for step in bar:
        for group in optimizer.param_groups:
            group["lr"] = lr * min(1.0, (step + 1) / warmup)
        batch = copy_batch([ids[i] for i in rng.sample(range(len(ids)), min(batch_size, len(ids)))], rng,
                           max_target, tokenizer.pad_token_id, tokenizer.eos_token_id, start_id)
        batch = {k: v.to(backbone.device) for k, v in batch.items()}
        optimizer.zero_grad(set_to_none=True)
        total = 0.0
        for part in team.my_parts(grad_accum):
            with autocast(precision, backbone.device):
                loss = _part_loss(backbone, batch, part, parts)
            if loss.requires_grad:
                scaler.scale(loss).backward()
            total += float(loss.detach())
        optimizer_step(team, optimizer, scaler, backbone.parameters(), 1.0)
        losses.append(team.sum_values({"loss": total})["loss"])
        bar.set_postfix(loss=f"{losses[-1]:.3f}", refresh=False)
    backbone.train(was_training)
    return losses


def _part_loss(backbone: T5ForConditionalGeneration, batch: dict[str, torch.Tensor], part: int,
               parts: int) -> torch.Tensor:  # fmt: skip
    """Rows ``part::parts`` of ``batch``: their summed token cross-entropy over the whole batch's count
    (one part: T5's own token-mean loss)."""
    rows = torch.arange(batch["labels"].shape[0], device=batch["labels"].device)[part::parts]
    if rows.numel() == 0:
        return torch.zeros((), device=batch["labels"].device)
    logits = copy_logits(backbone, {k: v[rows] for k, v in batch.items()} if parts > 1 else batch)
    if logits.dtype in (torch.float16, torch.bfloat16):  # autocast: the loss in float32, as T5's own
        logits = logits.float()
    summed = F.cross_entropy(logits.flatten(0, 1), batch["labels"][rows].flatten(),
                             ignore_index=IGNORE_INDEX, reduction="sum")
    return summed / (batch["labels"] != IGNORE_INDEX).sum()
