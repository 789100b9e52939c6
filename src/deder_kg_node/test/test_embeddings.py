"""Sentence encoders: the real all-MiniLM-L6-v2 offline, the lexical alternative, and their caches."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from deder_kg_node.embeddings import LexicalEncoder, SentenceEncoder, lexical_tokens, make_encoder, minilm_model_dir


@pytest.fixture(scope="module")
def minilm() -> SentenceEncoder:
    torch.set_num_threads(1)
    return SentenceEncoder()


def test_model_dir_is_located_without_network() -> None:
    assert (minilm_model_dir() / "model.safetensors").is_file()


def test_minilm_unit_norm_and_semantics(minilm: SentenceEncoder) -> None:
    rows = minilm.encode(["Fridge Is Open", "the fridge is opened", "Agent Holding Knife"])
    assert rows.shape == (3, 384) and rows.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(rows, axis=1), 1.0, atol=1e-5)
    sims = rows @ rows[0]
    # A paraphrase must be closer than an unrelated fact; fails if pooling or normalisation is wrong.
    assert sims[1] > sims[2] + 0.2


def test_minilm_batch_equals_single_and_cache_hits(minilm: SentenceEncoder) -> None:
    texts = ["Apple On CounterTop", "a much longer sentence about a knife lying in the drawer 3", "Egg In Fridge"]
    batch = minilm.encode(texts)
    hits = minilm.cache.hits
    again = minilm.encode(texts)
    assert minilm.cache.hits == hits + 3
    np.testing.assert_array_equal(batch, again)
    fresh = SentenceEncoder(cache_size=0)
    single = np.stack([fresh.encode_one(t) for t in texts])
    # Mixed with other texts of every bucket, in a different order: still the same bits.
    mixed = fresh.encode(["filler"] * 2 + texts[::-1] + ["x " * 40, "Desk"])[2:5][::-1]
    np.testing.assert_array_equal(mixed, single)
    # Deterministic mode: an embedding does not depend on what else was encoded with it, bit for bit.
    np.testing.assert_array_equal(batch, single)
    assert len(fresh.cache) == 0 and fresh.bucketed  # the start-up probe found batching exact here
    unbatched = SentenceEncoder(cache_size=0)
    unbatched.bucketed = False  # the fallback when the probe fails: one unpadded forward per text
    alone = unbatched.encode(texts)
    np.testing.assert_array_equal(alone, unbatched.encode(["filler"] + texts)[1:])
    np.testing.assert_allclose(alone, single, atol=1e-5)
    batched = SentenceEncoder(cache_size=0, deterministic=False).encode(texts)
    # Padding in a batch must not change a sentence's embedding beyond float noise (pad tokens are masked).
    np.testing.assert_allclose(batched, single, atol=1e-5)


def test_lexical_tokens_split_camelcase_and_drop_fillers() -> None:
    assert lexical_tokens("On the CounterTop 1, you see a apple 2") == ["countertop", "counter", "top", "apple"]


def test_lexical_overlap_orders_relevance() -> None:
    enc = LexicalEncoder()
    sims = enc.similarity("put a clean apple in fridge", ["Apple On CounterTop", "Knife In Drawer", "Fridge Is Open"])
    assert sims[1] == 0.0 and sims[0] > 0.0 and sims[2] > 0.0
    np.testing.assert_allclose(np.linalg.norm(enc.encode(["Apple On CounterTop"]), axis=1), 1.0, atol=1e-6)
    assert enc.encode([""]).sum() == 0.0


def test_bad_input_is_a_clear_error() -> None:
    enc = LexicalEncoder()
    with pytest.raises(TypeError, match="sequence of strings"):
        enc.encode("not a list")
    with pytest.raises(TypeError, match="item 1"):
        enc.encode(["ok", 3])  # type: ignore[list-item]
    with pytest.raises(ValueError, match="unknown encoder"):
        make_encoder("bm25")
    assert enc.similarity("x", []).shape == (0,)


def test_make_encoder_shares_one_instance() -> None:
    assert make_encoder("lexical") is make_encoder("lexical")
    assert make_encoder("lexical", shared=False) is not make_encoder("lexical")
