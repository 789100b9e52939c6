"""Copy pretraining of a from-scratch T5 backbone (deder_training.learning.pretrain)."""

import random

import torch
from deder_msgs_py.prompts import reasoner_input

from deder_training.data.synthetic_steps import synthetic_records
from deder_training.learning.model_sizes import build_t5
from deder_training.learning.pretrain import copy_batch, copy_example, pretrain_copy
from deder_training.learning.tokenization import tokenizer_from_records


def test_copy_examples_are_windows_of_the_input() -> None:
    rng = random.Random(0)
    ids = list(range(10, 40))
    starts = set()
    for _ in range(200):
        source, target = copy_example(ids, rng, max_target=8)
        start = ids.index(target[0])
        assert source == ids and min(4, len(ids) - start) <= len(target) <= 8
        assert target == ids[start : start + len(target)]
        starts.add(start)
    assert 0 in starts and len(starts) > 10  # from the start half the time, elsewhere otherwise


def test_copy_batch_pads_and_shifts() -> None:
    batch = copy_batch([[5, 6, 7], [8, 9]], random.Random(1), max_target=4, pad=0, eos=1, start_id=0)
    labels, dec = batch["labels"], batch["decoder_input_ids"]
    for row in range(2):
        valid = labels[row][labels[row] != -100].tolist()
        assert valid[-1] == 1  # every target ends in EOS
        assert dec[row, 0] == 0 and dec[row, 1 : len(valid)].tolist() == valid[:-1]  # teacher forcing
    assert batch["attention_mask"][1].tolist() == [1, 1, 0]


def test_pretraining_teaches_the_backbone_to_copy() -> None:
    torch.manual_seed(0)
    rows = synthetic_records(n_episodes=6, seed=4)
    tokenizer = tokenizer_from_records(rows)
    backbone, _ = build_t5("tiny", tokenizer)
    texts = [reasoner_input(r["task"], r["subgraph"]) for r in rows]
    losses = pretrain_copy(backbone, tokenizer, texts, steps=40, batch_size=16, lr=3e-3, progress=False)
    assert len(losses) == 40
    assert sum(losses[-10:]) / 10 < 0.5 * sum(losses[:10]) / 10
