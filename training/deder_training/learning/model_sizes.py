"""Model size presets for Φ_R (T5) and Φ_P (GPT-2): ``tiny`` (CPU default) and ``paper``.

``paper`` has t5-small and gpt2 shapes. Pretrained weights (and their own tokenizers) are used when a
local directory or the Hugging Face cache holds them (``local_files_only=True``: never the network);
otherwise the backbone is built from config with random weights and the domain tokenizer.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import torch
from deder_planner_node.configuration_planner import PlannerConfig
from deder_planner_node.modeling_planner import PlanningPolicy
from deder_reasoner_node.configuration_reasoner import ReasonerConfig
from deder_reasoner_node.modeling_reasoner import ReasoningPolicy
from transformers import (
    AutoTokenizer,
    GPT2Config,
    GPT2LMHeadModel,
    PreTrainedTokenizerFast,
    T5Config,
    T5ForConditionalGeneration,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SizePreset:
    """Backbone shapes of one size and the hub ids whose pretrained weights it may load."""

    t5: dict
    gpt2: dict
    t5_hub_id: str | None
    gpt2_hub_id: str | None


SIZES: dict[str, SizePreset] = {
    # About 2.3M (T5) + 0.9M (GPT-2) parameters plus the embeddings of the domain vocabulary. Two layers,
    # not three: the decode loop is overhead-bound, so a layer less is a faster step (docs/RESULTS.md).
    "tiny": SizePreset(
        t5=dict(d_model=192, d_kv=48, d_ff=768, num_layers=2, num_decoder_layers=2, num_heads=4),
        gpt2=dict(n_embd=192, n_layer=2, n_head=4, n_positions=320),
        t5_hub_id=None,
        gpt2_hub_id=None,
    ),
    # t5-small (d_model 512, 6+6 layers, 8 heads, d_ff 2048) and gpt2 (768, 12 layers, 12 heads).
    "paper": SizePreset(
        t5=dict(d_model=512, d_kv=64, d_ff=2048, num_layers=6, num_decoder_layers=6, num_heads=8),
        gpt2=dict(n_embd=768, n_layer=12, n_head=12, n_positions=1024),
        t5_hub_id="t5-small",
        gpt2_hub_id="gpt2",
    ),
}


def _preset(size: str) -> SizePreset:
    if size not in SIZES:
        raise ValueError(f"unknown model size {size!r}; choose one of {sorted(SIZES)}")
    return SIZES[size]


def _pretrained(cls, source: str | Path | None):
    """(model, tokenizer) from a local dir / the HF cache, or None when absent (never downloads)."""
    if source is None:
        return None
    try:
        model = cls.from_pretrained(str(source), local_files_only=True)
        tokenizer = AutoTokenizer.from_pretrained(str(source), local_files_only=True)
    except (OSError, ValueError) as exc:
        log.info("no local pretrained weights for %s (%s); building from config", source, exc)
        return None
    log.info("loaded pretrained %s from %s", cls.__name__, source)
    model.deder_pretrained = True  # distill skips copy pretraining for real pretrained weights
    return model, tokenizer


def build_t5(size: str, tokenizer: PreTrainedTokenizerFast, pretrained: str | Path | None = None):
    """T5 backbone for ``size``: (model, tokenizer); pretrained (with its tokenizer) when available."""
    preset = _preset(size)
    found = _pretrained(T5ForConditionalGeneration, pretrained or preset.t5_hub_id)
    if found is not None:
        return found
    config = T5Config(
        vocab_size=len(tokenizer), pad_token_id=tokenizer.pad_token_id, eos_token_id=tokenizer.eos_token_id,
        decoder_start_token_id=tokenizer.pad_token_id, dropout_rate=0.0, **preset.t5,
    )  # fmt: skip
    return T5ForConditionalGeneration(config), tokenizer


def build_gpt2(size: str, tokenizer: PreTrainedTokenizerFast, pretrained: str | Path | None = None):
    """GPT-2 backbone for ``size``: (model, tokenizer); pretrained (with its tokenizer) when available."""
    preset = _preset(size)
    found = _pretrained(GPT2LMHeadModel, pretrained or preset.gpt2_hub_id)
    if found is not None:
        model, tok = found
        if tok.pad_token is None:
            tok.pad_token = tok.eos_token  # GPT-2 has no pad token; padded positions are masked anyway
        return model, tok
    config = GPT2Config(
        vocab_size=len(tokenizer), bos_token_id=tokenizer.eos_token_id, eos_token_id=tokenizer.eos_token_id,
        pad_token_id=tokenizer.pad_token_id, resid_pdrop=0.0, embd_pdrop=0.0, attn_pdrop=0.0, **preset.gpt2,
    )  # fmt: skip
    return GPT2LMHeadModel(config), tokenizer


def build_reasoning_policy(
    size: str, tokenizer: PreTrainedTokenizerFast, config: ReasonerConfig | None = None,
    seed: int = 0, pretrained: str | Path | None = None,
) -> ReasoningPolicy:  # fmt: skip
    """An untrained (or pretrained-backbone) Φ_R of ``size``; seeded, so equal seeds give equal weights."""
    torch.manual_seed(seed)
    backbone, tok = build_t5(size, tokenizer, pretrained)
    return ReasoningPolicy(config or ReasonerConfig(), backbone, tok)


def build_planning_policy(
    size: str, tokenizer: PreTrainedTokenizerFast, config: PlannerConfig | None = None,
    seed: int = 0, pretrained: str | Path | None = None,
) -> PlanningPolicy:  # fmt: skip
    """An untrained (or pretrained-backbone) Φ_P of ``size``; seeded, so equal seeds give equal weights."""
    torch.manual_seed(seed)
    backbone, tok = build_gpt2(size, tokenizer, pretrained)
    cfg = config or PlannerConfig(max_input_tokens=min(256, backbone.config.n_positions - 40))
    return PlanningPolicy(cfg, backbone, tok)
