"""Retriever F(τ, C) -> C_k (paper §4.1): the top-k examples of the growing D_Rtn by the inner product
E(τ)ᵀE(c) of all-MiniLM-L6-v2 sentence embeddings, each example embedded once and kept."""

from __future__ import annotations

import random
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from deder_kg_node.embeddings import Encoder, make_encoder

from deder_training.rationales.queries import retrieval_text


class ExampleRetriever:
    """The example pool C (seed examples, then accepted tuples c = (o, a, h, R)) with its embeddings."""

    def __init__(self, encoder: Encoder | str = "minilm", examples: Iterable[Mapping[str, Any]] = ()) -> None:
        self.encoder = make_encoder(encoder) if isinstance(encoder, str) else encoder
        self.examples: list[Mapping[str, Any]] = []
        # (n, d) unit rows, grown in chunks so adding one example does not copy the whole matrix.
        self._matrix = np.zeros((0, self.encoder.dim), dtype=np.float32)
        self._size = 0
        self.add_many(list(examples))

    def __len__(self) -> int:
        return self._size

    def add_many(self, examples: Sequence[Mapping[str, Any]]) -> None:
        """Add examples to C; their embeddings are computed in one batch."""
        if not examples:
            return
        rows = self.encoder.encode([retrieval_text(e) for e in examples])
        need = self._size + len(examples)
        if need > self._matrix.shape[0]:
            grown = np.zeros((max(need, 2 * self._matrix.shape[0], 64), self.encoder.dim), dtype=np.float32)
            grown[: self._size] = self._matrix[: self._size]
            self._matrix = grown
        self._matrix[self._size : need] = rows
        self._size = need
        self.examples.extend(examples)

    def add(self, example: Mapping[str, Any]) -> None:
        """Add one accepted tuple to C."""
        self.add_many([example])

    def scores(self, row: Mapping[str, Any]) -> np.ndarray:
        """S(τ, c) = E(τ)ᵀE(c) for every example in C, shape (n,)."""
        query = self.encoder.encode([retrieval_text(row)])[0]
        return self._matrix[: self._size] @ query

    def retrieve(
        self,
        row: Mapping[str, Any],
        k: int,
        attempt: int = 0,
        seed: int | str = 0,
        exclude: Iterable[int] = (),
        sample_fraction: float = 0.5,
    ) -> list[int]:
        """Indices of the top-k examples for transition ``row``, best first.

        Attempt 0 searches all of C. A retry (Algorithm 2 starts over after a critic rejection) first
        samples a subset C ~ D_Rtn, seeded by ``seed`` and ``attempt``, and skips ``exclude`` (the
        examples already tried) while enough remain, so it sees different examples.
        """
        if k < 0:
            raise ValueError(f"k must be >= 0, got {k}")
        if k == 0 or self._size == 0:
            return []
        candidates = np.arange(self._size)
        if attempt > 0:
            rng = random.Random(f"{seed}:{attempt}")
            size = max(k, int(round(sample_fraction * self._size)))
            if size < self._size:
                candidates = np.array(sorted(rng.sample(range(self._size), size)))
            skip = set(exclude)
            kept = np.array([i for i in candidates if i not in skip], dtype=int)
            if len(kept) >= k:
                candidates = kept
        scores = self.scores(row)[candidates]
        # Stable sort: equal scores keep pool order, so a rerun retrieves the same examples.
        order = np.argsort(-scores, kind="stable")[:k]
        return [int(candidates[i]) for i in order]

    def get(self, indices: Sequence[int]) -> list[Mapping[str, Any]]:
        """The examples at ``indices``."""
        return [self.examples[i] for i in indices]
