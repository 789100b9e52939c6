"""Copy pretraining of a from-scratch T5 backbone (deder_training.learning.pretrain)."""

import random

import torch
from deder_msgs_py.prompts import reasoner_input

from deder_training.data.synthetic_steps import synthetic_records
from deder_training.learning.model_sizes import build_t5
from deder_training.learning.pretrain import copy_batch, copy_example, copy_logits, pretrain_copy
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


def test_the_compact_copy_pass_gives_hf_loss_and_gradients() -> None:
    """copy_logits through the compact encoder and decoder against HF's T5 call on a padded batch: the
    same token-mean loss and the same gradient on every parameter, from a backbone past its init."""
    torch.manual_seed(1)
    rows = synthetic_records(n_episodes=4, seed=2)
    tokenizer = tokenizer_from_records(rows)
    backbone, _ = build_t5("tiny", tokenizer)
    texts = [reasoner_input(r["task"], r["subgraph"]) for r in rows]
    pretrain_copy(backbone, tokenizer, texts, steps=5, batch_size=8, lr=3e-3, progress=False)
    ids = [x[: 12 + 5 * i] for i, x in enumerate(tokenizer(texts[:6], add_special_tokens=False)["input_ids"])]
    batch = copy_batch(ids, random.Random(0), 12, tokenizer.pad_token_id, tokenizer.eos_token_id,
                       backbone.config.decoder_start_token_id)
    assert bool((batch["attention_mask"] == 0).any())  # really padded

    def run(compact: bool):
        backbone.zero_grad(set_to_none=True)
        if compact:
            logits = copy_logits(backbone, batch)
            loss = torch.nn.functional.cross_entropy(logits.flatten(0, 1), batch["labels"].flatten(), ignore_index=-100)
        else:
            loss = backbone(**batch).loss
        loss.backward()
        return loss.detach(), {k: p.grad.clone() for k, p in backbone.named_parameters() if p.grad is not None}

    ref_loss, ref_grad = run(False)
    loss, grad = run(True)
    torch.testing.assert_close(loss, ref_loss, atol=1e-5, rtol=1e-5)
    assert grad.keys() == ref_grad.keys() and len(ref_grad) > 10
    for name, g in ref_grad.items():
        torch.testing.assert_close(grad[name], g, atol=1e-4, rtol=1e-3, msg=name)
