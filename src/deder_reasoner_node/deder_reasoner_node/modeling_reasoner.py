"""Reasoning-policy Φ_R = Φ_Dec ∘ Ψ ∘ Φ_Enc on T5 with per-rationale soft prompt pools (paper §4.2).

Slot i's encoder input is [θ_Pre(i); text; θ_Pos(i)], the decoder input is [θ_Dec(i); <start>; r_i].
Single-step: the m slots of a step run as one encoder batch, Ψ mixes them, one batched greedy decode
writes all m rationales. Iterative: slot i is a separate call whose text also holds query q_i and the
rationales written so far, and Ψ is skipped; both modes share every other line of code.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from deder_msgs_py.prompts import QUERIES
from deder_pretrained.likelihood import IGNORE_INDEX, sequence_log_likelihood
from deder_pretrained.policy import PretrainedPolicy
from deder_task.grounding import iterative_reasoner_input, reasoner_input
from torch import nn
from transformers import PreTrainedTokenizerFast, T5ForConditionalGeneration

from deder_pretrained import checkpoint as ckpt
from deder_reasoner_node.configuration_reasoner import ReasonerConfig
from deder_reasoner_node.decoding import _lm_logits, greedy_decode
from deder_reasoner_node.fast_decoder import fast_greedy_decode, teacher_forced_layers
from deder_reasoner_node.packed_encoder import packed_encode
from deder_reasoner_node.prompt_attention import PromptedAttention

POOL_NAMES = ("prefix", "postfix", "decoder_prompt")


#: The fixed cost of one more decoder call, in decoder positions (measured on the tiny size;
#: docs/RESULTS.md).
GROUP_CALL_POSITIONS = 100
#: Steps per batched decode in generate_batch: larger batches are cut into chunks of similar input
#: length (the fastest measured on the tiny size; docs/RESULTS.md).
GENERATE_CHUNK = 32


def slot_length_groups(slot_lengths: Sequence[int], rows: int, prompt_length: int,
                       call_positions: int = GROUP_CALL_POSITIONS) -> list[list[int]]:
    """Partition the slots into decoder calls: slots sorted by target length, cut where it minimises
    the decoder positions (``rows`` x (prompt + longest target of the call)) plus ``call_positions`` per
    call. Exact over the m - 1 cut points (m = 7: 64 partitions)."""
    order = sorted(range(len(slot_lengths)), key=lambda s: slot_lengths[s])
    n = len(order)
    best: list[tuple[float, list[list[int]]]] = [(0.0, [])]
    for end in range(1, n + 1):  # best[end]: the cheapest partition of order[:end]
        options = []
        for begin in range(end):
            cost = (end - begin) * rows * (prompt_length + slot_lengths[order[end - 1]]) + call_positions
            options.append((best[begin][0] + cost, [*best[begin][1], order[begin:end]]))
        best.append(min(options, key=lambda x: x[0]))
    return best[n][1]


class ReasoningPolicy(PretrainedPolicy):
    """Φ_R: (task, subgraph text) -> m rationales, one per RL-specific query."""

    kind = "reasoning_policy"
    config_key = "reasoner"
    config_class = ReasonerConfig
    backbone_class = T5ForConditionalGeneration
    extra_files = ("prompt_pools.safetensors",)

    def __init__(
        self,
        config: ReasonerConfig,
        backbone: T5ForConditionalGeneration,
        tokenizer: PreTrainedTokenizerFast,
        queries: Sequence[str] = QUERIES,
    ) -> None:
        super().__init__()
        if len(queries) != config.m:
            raise ValueError(f"ReasoningPolicy: config.m={config.m} but {len(queries)} queries were given")
        if tokenizer.pad_token_id is None or tokenizer.eos_token_id is None:
            raise ValueError("ReasoningPolicy: the tokenizer needs a pad and an eos token")
        if len(tokenizer) > backbone.config.vocab_size:
            raise ValueError(
                f"ReasoningPolicy: tokenizer has {len(tokenizer)} tokens, backbone vocab_size is "
                f"{backbone.config.vocab_size}"
            )
        self.config, self.backbone, self.tokenizer, self.queries = config, backbone, tokenizer, tuple(queries)
        m, p, d = config.m, config.prompt_length, backbone.config.d_model
        embed = backbone.get_input_embeddings().weight
        std = float(embed.detach().std())
        self.prefix = nn.Parameter(self._query_prompts(p))  # (m, P, d) from the queries' embeddings
        self.postfix = nn.Parameter(torch.randn(m, p, d) * std)  # (m, P, d) random, as in the paper
        self.decoder_prompt = nn.Parameter(torch.randn(m, p, d) * std)  # (m, P, d)
        self.psi = PromptedAttention(d, config.psi_heads, config.psi, config.alpha)
        # "fast": fast_decoder's loops (greedy decoding and teacher forcing); "hf": the HF-module loops
        # they are tested against (same tokens, same log-likelihoods).
        self.decode_impl = "fast"

    @torch.no_grad()
    def _query_prompts(self, length: int) -> torch.Tensor:
        """θ_Pre(i) initialised from the token embeddings of query q_i, cycled to ``length`` tokens."""
        embed = self.backbone.get_input_embeddings()
        rows = []
        for query in self.queries:
            ids = self.tokenizer(query, add_special_tokens=False)["input_ids"] or [self.tokenizer.unk_token_id]
            idx = torch.tensor([ids[j % len(ids)] for j in range(length)])
            rows.append(embed(idx).clone())
        return torch.stack(rows)

    # ---- encoder side -------------------------------------------------------------------------------
    def _ids(self, texts: Sequence[str]) -> list[list[int]]:
        """Token ids of encoder texts, truncated to max_input_tokens (no EOS: θ_Pos closes the input)."""
        out = self.tokenizer(list(texts), add_special_tokens=False)["input_ids"]
        return [ids[: self.config.max_input_tokens] or [self.tokenizer.unk_token_id] for ids in out]

    def _embed_padded(self, token_lists: list[list[int]]) -> torch.Tensor:
        """Token embeddings of right-padded rows -> (N, Lmax, d)."""
        longest = max(len(t) for t in token_lists)
        ids = torch.full((len(token_lists), longest), self.tokenizer.pad_token_id, dtype=torch.long)
        for row, toks in enumerate(token_lists):
            ids[row, : len(toks)] = torch.tensor(toks)
        return self.backbone.get_input_embeddings()(ids.to(self.prefix.device))

    def encode(self, token_lists: list[list[int]], slots: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
        """Φ_Enc on rows [θ_Pre(slot); text; θ_Pos(slot); pad...] -> z (N, T, d), mask (N, T) bool."""
        p, device = self.config.prompt_length, self.prefix.device
        n, longest = len(token_lists), max(len(t) for t in token_lists)
        lengths = torch.tensor([len(t) for t in token_lists], device=device)
        ids = torch.full((n, longest), self.tokenizer.pad_token_id, dtype=torch.long, device=device)
        for row, toks in enumerate(token_lists):
            ids[row, : len(toks)] = torch.tensor(toks, device=device)
        slot_idx = torch.tensor(slots, device=device)
        text = self.backbone.get_input_embeddings()(ids)  # (N, L, d)
        rows = torch.cat([self.prefix[slot_idx], text, torch.zeros_like(self.postfix[slot_idx])], dim=1)
        # θ_Pos goes right after each row's own text, so padding never separates it from the text.
        post_pos = p + lengths[:, None] + torch.arange(p, device=device)  # (N, P)
        rows = rows.index_put((torch.arange(n, device=device)[:, None], post_pos), self.postfix[slot_idx])
        mask = torch.arange(rows.shape[1], device=device)[None] < (2 * p + lengths)[:, None]  # (N, T)
        z = self.backbone.encoder(inputs_embeds=rows, attention_mask=mask.long()).last_hidden_state
        return z, mask

    def prompted_encodings(
        self, tasks: Sequence[str], subgraphs: Sequence[str], previous: Sequence[Sequence[str]] | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """ẑ = Ψ(Φ_Enc(g; θ_Pre, θ_Pos)) for a batch of steps -> (B, m, T, d), mask (B, m, T).

        ``previous`` (iterative mode only) holds each step's earlier rationales, written into the text.
        """
        m = self.config.m
        if self.config.mode == "single_step":
            ids = self._ids([reasoner_input(t, g, self.config.ground_task) for t, g in zip(tasks, subgraphs, strict=True)])
            if self.config.shared_graph:
                lengths = [len(x) for x in ids]
                z, mask = packed_encode(self.backbone, self._embed_padded(ids), lengths, self.prefix, self.postfix)
                if not self.config.uses_psi:
                    return z, mask
                # The text positions [P, P + L) hold the same encoding in every slot; Ψ computes them once.
                pos = torch.arange(z.shape[2], device=z.device)[None]
                p, ends = self.config.prompt_length, torch.tensor(lengths, device=z.device)[:, None]
                return self.psi(z, mask, (pos >= p) & (pos < p + ends)), mask
            token_lists = [row for row in ids for _ in range(m)]  # each slot gets its own copy of the text
        else:
            if previous is None:
                raise ValueError("iterative mode needs the earlier rationales of every step")
            texts = [
                iterative_reasoner_input(t, g, self.queries[i], list(prev[:i]), self.config.ground_task)
                for t, g, prev in zip(tasks, subgraphs, previous, strict=True)
                for i in range(m)
            ]
            token_lists = self._ids(texts)
        z, mask = self.encode(token_lists, list(range(m)) * len(tasks))
        z, mask = z.view(len(tasks), m, *z.shape[1:]), mask.view(len(tasks), m, -1)
        return (self.psi(z, mask) if self.config.uses_psi else z), mask

    # ---- decoder side -------------------------------------------------------------------------------
    def rationale_log_likelihood(
        self, z_hat: torch.Tensor, mask: torch.Tensor, rationales: Sequence[Sequence[str]],
        call_positions: int = GROUP_CALL_POSITIONS,
    ) -> torch.Tensor:
        """log Φ_Dec(r_i | ẑ_i; θ_Dec(i)) for every step and slot, teacher-forced -> (B, m).

        The slots' rationales differ a lot in length (a target is 3 tokens, a state 10-24), so the rows
        are decoded in groups of slots of similar length (``slot_length_groups``) instead of all padded
        to the longest: the same log-likelihoods (the decoder is causal and padding is ignored), with
        about a third fewer decoder positions on D_Rtn. A huge ``call_positions`` gives one call.
        """
        b, m, t, d = z_hat.shape
        flat = [r for rs in rationales for r in rs]
        if len(flat) != b * m:
            raise ValueError(f"expected {m} rationales per step, got {[len(rs) for rs in rationales]}")
        cap = self.config.max_target_tokens
        eos = self.tokenizer.eos_token_id
        targets = [ids[: cap - 1] + [eos] for ids in self.tokenizer(flat, add_special_tokens=False)["input_ids"]]
        slot_len = [max(len(targets[r * m + s]) for r in range(b)) for s in range(m)]
        z_rows, mask_rows = z_hat.reshape(b * m, t, d), mask.reshape(b * m, t)
        order, parts = [], []
        for group in slot_length_groups(slot_len, b, self.config.prompt_length, call_positions):
            rows = [r * m + s for r in range(b) for s in group]
            order += rows
            parts.append(self._teacher_forced(z_rows, mask_rows, [targets[i] for i in rows], rows))
        ll = torch.cat(parts)
        inverse = torch.empty(b * m, dtype=torch.long, device=ll.device)
        inverse[torch.tensor(order, device=ll.device)] = torch.arange(b * m, device=ll.device)
        return ll[inverse].view(b, m)

    def _teacher_forced(self, z_rows: torch.Tensor, mask_rows: torch.Tensor, targets: list[list[int]],
                        rows: list[int]) -> torch.Tensor:
        """Sequence log-likelihood of ``targets`` (token ids ending in EOS) for flat rows ``rows`` of ẑ."""
        m, device = self.config.m, z_rows.device
        longest = max(len(x) for x in targets)
        labels = torch.full((len(rows), longest), IGNORE_INDEX, dtype=torch.long, device=device)
        dec_in = torch.full((len(rows), longest), self.tokenizer.pad_token_id, dtype=torch.long, device=device)
        start = self.backbone.config.decoder_start_token_id
        for row, ids in enumerate(targets):
            labels[row, : len(ids)] = torch.tensor(ids)
            dec_in[row, : len(ids)] = torch.tensor([start] + ids[:-1])
        index = torch.tensor(rows, device=device)
        embeds = torch.cat([self.decoder_prompt[index % m], self.backbone.get_input_embeddings()(dec_in)], dim=1)
        if self.decode_impl == "fast" and not (self.training and self.backbone.config.dropout_rate > 0):
            hidden = teacher_forced_layers(self.backbone, embeds, z_rows[index], mask_rows[index])
        else:  # HF's stack: the reference, and dropout where the backbone's config has it
            hidden = self.backbone.decoder(
                inputs_embeds=embeds,
                encoder_hidden_states=z_rows[index],
                encoder_attention_mask=mask_rows[index].long(),
            ).last_hidden_state
        hidden = hidden[:, self.config.prompt_length :]  # drop the prompt positions
        return sequence_log_likelihood(_lm_logits(self.backbone, hidden), labels)

    def _decode(self, z_hat: torch.Tensor, mask: torch.Tensor, slots: list[int], max_new_tokens: int) -> list[str]:
        """Greedy-decode rows of ẑ (N, T, d) with their slots' decoder prompts into strings."""
        prompt = self.decoder_prompt[torch.tensor(slots, device=z_hat.device)]
        decode = fast_greedy_decode if self.decode_impl == "fast" else greedy_decode
        ids = decode(self.backbone, z_hat, mask.long(), prompt, max_new_tokens)
        return [self.tokenizer.decode(x, skip_special_tokens=True).strip() for x in ids]

    @torch.no_grad()
    def generate_batch(self, tasks: Sequence[str], subgraphs: Sequence[str],
                       max_new_tokens: int | None = None) -> list[list[str]]:
        """m rationales for each of a batch of steps (single-step: one decode; iterative: m decodes).

        More than GENERATE_CHUNK steps are decoded in chunks of steps of similar input length (less
        padding; each step's rationales are the same as decoded alone), returned in the order given.
        ``max_new_tokens``: the decoding budget per rationale for this call (None: the config's).
        """
        if len(tasks) != len(subgraphs):
            raise ValueError(f"generate_batch: {len(tasks)} tasks but {len(subgraphs)} subgraphs")
        budget = self.config.max_new_tokens if max_new_tokens is None else max_new_tokens
        if not isinstance(budget, int) or isinstance(budget, bool) or budget < 1:
            raise ValueError(f"generate_batch: max_new_tokens must be a positive int, got {budget!r}")
        if len(tasks) > GENERATE_CHUNK:
            lengths = [len(x) for x in self._ids([reasoner_input(t, g, self.config.ground_task) for t, g in zip(tasks, subgraphs, strict=True)])]
            order = sorted(range(len(tasks)), key=lengths.__getitem__)
            out: list[list[str]] = [[] for _ in tasks]
            for start in range(0, len(order), GENERATE_CHUNK):
                part = order[start : start + GENERATE_CHUNK]
                for i, rationales in zip(part, self.generate_batch([tasks[i] for i in part], [subgraphs[i] for i in part], budget), strict=True):
                    out[i] = rationales
            return out
        m = self.config.m
        with self.evaluating():
            if self.config.mode == "single_step":
                z_hat, mask = self.prompted_encodings(tasks, subgraphs)
                flat = self._decode(z_hat.flatten(0, 1), mask.flatten(0, 1), list(range(m)) * len(tasks), budget)
                return [flat[i * m : (i + 1) * m] for i in range(len(tasks))]
            written: list[list[str]] = [[] for _ in tasks]
            for i in range(m):  # m sequential calls, each conditioned on the rationales written so far
                texts = [iterative_reasoner_input(t, g, self.queries[i], w, self.config.ground_task) for t, g, w in zip(tasks, subgraphs, written, strict=True)]
                z, mask = self.encode(self._ids(texts), [i] * len(tasks))
                for rs, r in zip(written, self._decode(z, mask, [i] * len(tasks), budget), strict=True):
                    rs.append(r)
            return written

    def generate(self, task: str, subgraph: str, max_new_tokens: int | None = None) -> list[str]:
        """Φ_R(g): the m rationales for one step, in deder_msgs_py.prompts.QUERIES order."""
        return self.generate_batch([task], [subgraph], max_new_tokens)[0]

    # ---- checkpoints (the directory itself: deder_pretrained.policy) -------------------------------
    def tensor_groups(self) -> dict[str, dict[str, torch.Tensor]]:
        """The backbone and Ψ in model.safetensors, the prompt pools θ_Pre, θ_Pos, θ_Dec apart."""
        weights = {k: v for k, v in ckpt.unique_state_dict(self).items() if k not in POOL_NAMES}
        return {"model.safetensors": weights, "prompt_pools.safetensors": {k: getattr(self, k) for k in POOL_NAMES}}

    def policy_meta(self) -> dict[str, Any]:
        """The query texts, stored beside the config so a checkpoint answers the queries it was trained on."""
        return {"queries": list(self.queries)}

    @classmethod
    def from_parts(cls, config: ReasonerConfig, backbone: T5ForConditionalGeneration,
                   tokenizer: PreTrainedTokenizerFast, meta: dict[str, Any]) -> ReasoningPolicy:
        return cls(config, backbone, tokenizer, meta["queries"])
