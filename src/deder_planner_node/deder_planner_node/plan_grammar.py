"""Constrained decoding for Φ_P: the Table A.6 plan grammar over the objects present in the KG.

The admissible plan strings for a set of KG entities are enumerated and tokenized into a prefix trie;
during beam search a beam may only continue with a token the trie allows after its prefix, and may end
(EOS) only on a complete plan. Enumeration works with any tokenizer (word level or GPT-2 BPE).
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache

from deder_msgs_py.plans import PLAN_GRAMMAR, admissible_plans
from transformers import PreTrainedTokenizerBase

__all__ = ["PLAN_GRAMMAR", "PlanTrie", "admissible_plans", "build_trie", "plan_token_ids", "plans_trie"]

_MARKER = "=>"  # plans are tokenized after the planner prompt's marker, exactly as in training


def plan_token_ids(tokenizer: PreTrainedTokenizerBase, plan: str) -> list[int]:
    """Token ids of ``plan`` as it follows the planner prompt's marker (no EOS)."""
    head = tokenizer(_MARKER, add_special_tokens=False)["input_ids"]
    full = tokenizer(f"{_MARKER} {plan.strip()}", add_special_tokens=False)["input_ids"]
    if full[: len(head)] != head:
        raise ValueError(f"tokenizer does not split plans at the marker: {plan!r}")
    return full[len(head) :]


class PlanTrie:
    """Prefix trie over the token ids of admissible plans (+ EOS); ``allowed(prefix)`` -> next ids."""

    def __init__(self, sequences: Iterable[list[int]], eos_id: int) -> None:
        self._next: dict[tuple[int, ...], set[int]] = {}
        for seq in sequences:
            full = [*seq, eos_id]
            for i in range(len(full)):
                self._next.setdefault(tuple(full[:i]), set()).add(full[i])

    def allowed(self, prefix: tuple[int, ...]) -> list[int]:
        """Token ids that may follow ``prefix``; empty when the prefix left the grammar."""
        return sorted(self._next.get(prefix, ()))

    def __len__(self) -> int:
        return len(self._next)


@lru_cache(maxsize=4096)
def _word_ids(tokenizer: PreTrainedTokenizerBase, word: str) -> tuple[int, ...]:
    return tuple(plan_token_ids(tokenizer, word))


def _plan_ids(tokenizer: PreTrainedTokenizerBase, plans: list[str]) -> list[list[int]]:
    """Token ids of many plans. Tokenizers that split on spaces (word level, GPT-2 byte level, Metaspace)
    tokenize a plan as the concatenation of its words, so each word is tokenized once (≈ 20x faster for
    a new entity set); a tokenizer for which a sample disagrees gets every plan tokenized in full."""
    concat = [[t for w in p.split() for t in _word_ids(tokenizer, w)] for p in plans]
    probe = max(range(len(plans)), key=lambda i: len(plans[i])) if plans else None
    if probe is None or concat[probe] == plan_token_ids(tokenizer, plans[probe]):
        return concat
    batch = tokenizer([f"{_MARKER} {p}" for p in plans], add_special_tokens=False)["input_ids"]
    head = len(tokenizer(_MARKER, add_special_tokens=False)["input_ids"])
    return [ids[head:] for ids in batch]


def _trie_of(tokenizer: PreTrainedTokenizerBase, plans: list[str]) -> PlanTrie:
    unk = tokenizer.unk_token_id
    # A plan naming a word outside the vocabulary could only be written as <unk>: not admissible.
    seqs = (ids for ids in _plan_ids(tokenizer, plans) if unk is None or unk not in ids)
    return PlanTrie(seqs, tokenizer.eos_token_id)


@lru_cache(maxsize=64)
def _cached_trie(tokenizer: PreTrainedTokenizerBase, entities: frozenset[str]) -> PlanTrie:
    return _trie_of(tokenizer, admissible_plans(entities))


def build_trie(tokenizer: PreTrainedTokenizerBase, entities: Iterable[str]) -> PlanTrie:
    """The (cached) trie of admissible plans over ``entities``; consecutive steps reuse it."""
    return _cached_trie(tokenizer, frozenset(entities))


@lru_cache(maxsize=256)
def _cached_plans_trie(tokenizer: PreTrainedTokenizerBase, plans: frozenset[str]) -> PlanTrie:
    return _trie_of(tokenizer, sorted(plans))


def plans_trie(tokenizer: PreTrainedTokenizerBase, plans: Iterable[str]) -> PlanTrie:
    """The (cached) trie of exactly ``plans`` (e.g. the plans the KG affords now)."""
    return _cached_plans_trie(tokenizer, frozenset(p.strip() for p in plans if p.strip()))
