"""V(o, h; g) = {x in g | S(x, (h, o)) >= δ}: the subgraph the reasoning-policy is prompted with.

S is the cosine similarity of sentence embeddings, taken as max(cos(x, h), cos(x, o)): a triple is
relevant if it bears on the goal or on what was just observed. Triples are scored in a natural-language
form (``alarm clock on desk``), which suits the sentence encoder better than CamelCase.

Determinism and size: at the type level, instance numbers are dropped and identical triples merge into
one, rendered with a count (``Drawer Is Closed x5``; repeats of an experience triple count too). Pinned
relations (the agent's task, place, hand and plan history) are always kept. Then the δ filter, then at
most ``top_k`` triples by score (ties by insertion order, scores rounded to 1e-4 so float noise cannot reorder them),
and the result is returned in a canonical order: task, agent state, world facts by first insertion,
experience oldest first. The same graph and text always give the same list.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from deder_kg_node.embeddings import Encoder, make_encoder
from deder_kg_node.graph import DEFAULT_PINNED, EmbodiedKG, KGConfig, Triple
from deder_kg_node.names import type_of

EXPERIENCE_RELATIONS = frozenset({"Did", "Failed"})
# δ per relevance function, chosen on the engine transcripts (docs/knowledge_graph.md): MiniLM cosines of
# related short texts sit around 0.4-0.8 and unrelated ones 0.1-0.3; lexical overlap is 0 when unrelated.
DEFAULT_DELTA = {"minilm": 0.35, "lexical": 0.15}
_CAMEL_PART = re.compile(r"[A-Z]+(?![a-z])|[A-Z]?[a-z]+|\d+")


@dataclass(frozen=True)
class Candidate:
    """One (possibly merged) triple of the graph, ready to be scored."""

    triple: Triple  # as rendered (count suffix included)
    text: str  # the natural-language form scored by a sentence encoder
    raw: str  # the CamelCase form, scored by the lexical encoder (its tokens split CamelCase themselves)
    relation: str
    seq: int  # first insertion, for stable order


def natural_text(triple: Sequence[str]) -> str:
    """``("AlarmClock", "On", "Desk")`` -> ``"alarm clock on desk"``: CamelCase split, lower-cased."""
    words: list[str] = []
    for part in triple:
        for word in str(part).split():
            pieces = _CAMEL_PART.findall(word) or [word]
            words.extend(p.lower() for p in pieces)
    return " ".join(words)


def candidates(kg: EmbodiedKG, level: str = "type") -> list[Candidate]:
    """The graph's triples at ``level`` (``type`` merges instances with counts, ``instance`` as stored)."""
    merged: dict[Triple, list[int]] = {}  # key -> [first seq, multiplicity]
    for (s, r, o), data in kg.edges():
        key = (type_of(s), r, type_of(o)) if level == "type" else (s, r, o)
        repeat = data["count"] if r in EXPERIENCE_RELATIONS else 1
        slot = merged.setdefault(key, [data["seq"], 0])
        slot[1] += repeat
    out = []
    for (s, r, o), (seq, n) in merged.items():
        shown = (s, r, f"{o} x{n}") if n > 1 else (s, r, o)
        out.append(Candidate(shown, natural_text((s, r, o)), f"{s} {r} {o}", relation=r, seq=seq))
    return out


def _group(relation: str) -> int:
    """Canonical block of a triple in the prompt: task, agent state, world facts, experience."""
    if relation == "Task":
        return 0
    if relation in ("At", "Holding"):
        return 1
    return 3 if relation in EXPERIENCE_RELATIONS else 2


_LOC = re.compile(r"You arrive at loc \d+\.\s*")
_NUMBER = re.compile(r"(?<=[a-z]) \d+\b")


def query_text(text: str) -> str:
    """An observation or task as a relevance query: engine ``loc N`` and instance numbers dropped.

    The triples are scored at the type level, so numbers carry no relevance; dropping them also makes
    repeated observations (``The cabinet 2 is closed.`` / ``... cabinet 3 ...``) hit the embedding cache.
    """
    return _NUMBER.sub("", _LOC.sub("", text or "")).strip()


def score_candidates(cands: Sequence[Candidate], observation: str, task: str, scorer: Encoder) -> np.ndarray:
    """S(x, (h, o)) for each candidate, shape (N,)."""
    if not cands:
        return np.zeros(0, dtype=np.float32)
    lexical = getattr(scorer, "name", "") == "lexical"
    triples = scorer.encode([c.raw if lexical else c.text for c in cands])  # (N, d)
    queries = scorer.encode([query_text(task), query_text(observation)])  # (2, d)
    return (triples @ queries.T).max(axis=1)


def retrieve_subgraph(
    kg: EmbodiedKG,
    observation: str,
    task: str,
    delta: float | None = None,
    scorer: Encoder | str | None = None,
    *,
    top_k: int = 32,
    pinned: Sequence[str] = DEFAULT_PINNED,
    level: str = "type",
) -> list[Triple]:
    """V: the triples of ``kg`` relevant to (``task``, ``observation``), deterministic and at most ``top_k``.

    Args:
        delta: the threshold δ; None takes the encoder's default (:data:`DEFAULT_DELTA`).
        scorer: an encoder (``SentenceEncoder``/``LexicalEncoder``) or its name; None means ``minilm``.
        pinned: relations kept whatever their score, earlier ones first when ``top_k`` cuts among them.
    """
    if level not in ("type", "instance"):
        raise ValueError(f"level must be 'type' or 'instance', got {level!r}")
    if top_k < 1:
        raise ValueError(f"top_k must be >= 1, got {top_k}")
    encoder = make_encoder(scorer or "minilm") if scorer is None or isinstance(scorer, str) else scorer
    if delta is None:
        delta = DEFAULT_DELTA.get(getattr(encoder, "name", ""), 0.3)
    cands = candidates(kg, level)
    scores = np.round(score_candidates(cands, observation, task, encoder).astype(np.float64), 4)
    rank = {r: n for n, r in enumerate(pinned)}
    unpinned = len(rank)
    ranked = sorted(
        (i for i, c in enumerate(cands) if c.relation in rank or scores[i] >= delta),
        key=lambda i: (rank.get(cands[i].relation, unpinned), -scores[i], cands[i].seq),
    )[:top_k]
    chosen = sorted(ranked, key=lambda i: (_group(cands[i].relation), cands[i].seq))
    return [cands[i].triple for i in chosen]


def retrieve_with_config(kg: EmbodiedKG, observation: str, task: str, config: KGConfig) -> list[Triple]:
    """:func:`retrieve_subgraph` with every knob taken from a :class:`KGConfig`."""
    return retrieve_subgraph(
        kg, observation, task, config.delta, config.encoder,
        top_k=config.top_k, pinned=config.pinned, level=config.level,
    )
