"""Constrained decoding for Φ_P: the Table A.6 plan grammar over the objects present in the KG.

The admissible plan strings for a set of KG entities are enumerated and tokenized into a prefix trie;
during beam search a beam may only continue with a token the trie allows after its prefix, and may end
(EOS) only on a complete plan. Enumeration works with any tokenizer (word level or GPT-2 BPE).
"""

from __future__ import annotations

from collections.abc import Iterable
from functools import lru_cache

from deder_msgs_py.plans import PLAN_GRAMMAR, admissible_plans, plan_names
from transformers import PreTrainedTokenizerBase

__all__ = ["PLAN_GRAMMAR", "GrammarTrie", "PlanTrie", "admissible_plans", "build_trie", "plan_token_ids", "plans_trie"]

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


class GrammarTrie:
    """The trie of every admissible plan over a set of entities (``admissible_plans``), walked lazily.

    A plan's token ids are its words' ids one after another (checked by ``_concatenates``), so instead
    of enumerating the |names|^2 two-argument plans, ``allowed(prefix)`` reads the prefix as a verb
    followed by words of a token trie of the names, and answers what may come next: the same ids as
    ``PlanTrie`` over the enumerated plans, for a new entity set in a fraction of the time (a KG step
    that sees a new object would otherwise spend more on the trie than on Φ_P).
    """

    def __init__(self, tokenizer: PreTrainedTokenizerBase, entities: Iterable[str]) -> None:
        unk, self._eos = tokenizer.unk_token_id, tokenizer.eos_token_id
        ok = lambda ids: bool(ids) and (unk is None or unk not in ids)  # noqa: E731
        names = plan_names(entities)
        self._under: dict[tuple[int, ...], set[str]] = {}  # ids prefix -> the names whose ids start so
        self._next: dict[tuple[int, ...], set[int]] = {}  # ids prefix -> the ids that follow in a name
        self._ends: dict[tuple[int, ...], list[str]] = {}  # ids -> the names written so
        for name in names:
            ids = _word_ids(tokenizer, name)
            if not ok(ids):  # a name outside the vocabulary could only be written as <unk>
                continue
            for i in range(len(ids) + 1):
                self._under.setdefault(ids[:i], set()).add(name)
                if i < len(ids):
                    self._next.setdefault(ids[:i], set()).add(ids[i])
            self._ends.setdefault(ids, []).append(name)
        written = set().union(*self._ends.values())
        self._verbs = []  # (verb ids, ((literal or None, literal ids), ...) per argument)
        for verb, pattern in PLAN_GRAMMAR.items():
            args = tuple((None, ()) if a in ("O", "R") else (a, _word_ids(tokenizer, a)) for a in pattern)
            if not (ok(_word_ids(tokenizer, verb)) and all(a is None or ok(ids) for a, ids in args)):
                continue
            # Only a verb with some plan: an object other than the literal after it, and for two
            # names two different ones.
            literals = {a for a, _ in args if a is not None}
            if args and (not written - literals or (len(args) == 2 and args[1][0] is None and len(written) < 2)):
                continue
            self._verbs.append((_word_ids(tokenizer, verb), args))
        self._memo: dict[tuple[int, ...], list[int]] = {}

    def allowed(self, prefix: tuple[int, ...]) -> list[int]:
        """Token ids that may follow ``prefix``; empty when the prefix left the grammar."""
        if prefix not in self._memo:
            out: set[int] = set()
            for verb_ids, args in self._verbs:
                n = len(verb_ids)
                if prefix[:n] == verb_ids[: len(prefix)]:
                    if len(prefix) < n:
                        out.add(verb_ids[len(prefix)])
                    else:
                        self._after(args, 0, prefix[n:], None, out)
            self._memo[prefix] = sorted(out)
        return self._memo[prefix]

    def _after(self, args, i: int, rest: tuple[int, ...], first: str | None, out: set[int]) -> None:
        """Add to ``out`` what may follow ``rest``, the tokens after argument ``i - 1`` (``first``: the
        first argument's name; no argument repeats another, as in admissible_plans)."""
        if i == len(args):
            if not rest:
                out.add(self._eos)
            return
        literal, literal_ids = args[i]
        if literal is not None:  # a fixed word (HeatObject's Microwave): exactly its ids
            if rest[: len(literal_ids)] == literal_ids[: len(rest)]:
                if len(rest) < len(literal_ids):
                    out.add(literal_ids[len(rest)])
                else:
                    self._after(args, i + 1, rest[len(literal_ids) :], first, out)
            return
        # The names this argument may not be: the first argument's, or a literal that follows it.
        taken = {first} if first is not None else {a for a, _ in args[i + 1 :] if a is not None}
        for j in range(len(rest) + 1):  # the name may end after any j tokens of the rest
            word = rest[:j]
            if word not in self._under:
                return
            if j == len(rest):  # inside a name: a token that leads on to some name it may be
                out.update(t for t in self._next.get(word, ()) if self._under[(*word, t)] - taken)
            for name in self._ends.get(word, ()):
                if name not in taken:
                    self._after(args, i + 1, rest[j:], first if first is not None else name, out)


def _concatenates(tokenizer: PreTrainedTokenizerBase, entities: frozenset[str]) -> bool:
    """Whether a plan over the two longest entity names tokenizes as its words' ids one after another
    (``_plan_ids``' probe)."""
    longest = sorted((e.strip() for e in entities if e and e.strip()), key=len)[-2:] or ["End"]
    probe = " ".join(["PickupObject", *longest])
    return [t for w in probe.split() for t in _word_ids(tokenizer, w)] == plan_token_ids(tokenizer, probe)


@lru_cache(maxsize=64)
def _cached_trie(tokenizer: PreTrainedTokenizerBase, entities: frozenset[str]) -> PlanTrie | GrammarTrie:
    if _concatenates(tokenizer, entities):
        return GrammarTrie(tokenizer, entities)
    return _trie_of(tokenizer, admissible_plans(entities))


def build_trie(tokenizer: PreTrainedTokenizerBase, entities: Iterable[str]) -> PlanTrie | GrammarTrie:
    """The (cached) trie of admissible plans over ``entities``; consecutive steps reuse it."""
    return _cached_trie(tokenizer, frozenset(entities))


@lru_cache(maxsize=256)
def _cached_plans_trie(tokenizer: PreTrainedTokenizerBase, plans: frozenset[str]) -> PlanTrie:
    return _trie_of(tokenizer, sorted(plans))


def plans_trie(tokenizer: PreTrainedTokenizerBase, plans: Iterable[str]) -> PlanTrie:
    """The (cached) trie of exactly ``plans`` (e.g. the plans the KG affords now)."""
    return _cached_plans_trie(tokenizer, frozenset(p.strip() for p in plans if p.strip()))
