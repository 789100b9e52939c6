"""L_Rtn and L_Con: shapes, Algorithm 1's triplets, and L_Con pulling same-plan KGs together."""

import random

import pytest
import torch
from deder_reasoner_node.losses import contrastive_loss, rationale_loss, slot_distance, slot_embeddings

from deder_training.learning.distill import contrastive_triplets


def test_rationale_loss_is_the_negative_summed_log_likelihood() -> None:
    ll = torch.tensor([[-1.0, -2.0], [-3.0, -4.0]])
    assert rationale_loss(ll).item() == pytest.approx(5.0)
    with pytest.raises(ValueError, match="batch, m"):
        rationale_loss(torch.zeros(3))
    # Weighted: -mean over rows of Σ_i w_i ll_i; all-ones weights are the paper's sum.
    assert rationale_loss(ll, (1.0, 1.0)).item() == pytest.approx(5.0)
    assert rationale_loss(ll, (1.0, 0.25)).item() == pytest.approx((1 + 0.5 + 3 + 1) / 2)
    with pytest.raises(ValueError, match="2 rationales"):
        rationale_loss(ll, (1.0,))


def test_rationale_weights_are_validated_and_survive_the_json_round_trip() -> None:
    from deder_reasoner_node.configuration_reasoner import ReasonerConfig

    config = ReasonerConfig(rationale_weights=[1, 0.3, 0.3, 1, 1, 1, 1])
    assert config.rationale_weights == (1.0, 0.3, 0.3, 1.0, 1.0, 1.0, 1.0)
    import json

    assert ReasonerConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    for bad in ([1.0] * 3, [1, -1, 1, 1, 1, 1, 1], "heavy"):
        with pytest.raises(ValueError, match="rationale_weights"):
            ReasonerConfig(rationale_weights=bad)


def test_triplets_follow_algorithm_1(records) -> None:
    triplets = contrastive_triplets(records, range(len(records)), random.Random(0))
    assert len(triplets) > len(records) // 2
    for a, p, n in triplets:
        assert p != a and records[p]["plan"] == records[a]["plan"]
        assert records[n]["episode"] == records[a]["episode"]
        assert abs(records[n]["step"] - records[a]["step"]) == 1
        assert records[n]["plan"] != records[a]["plan"]


def test_contrastive_loss_is_zero_once_the_margin_is_met() -> None:
    a = torch.zeros(1, 7, 4)
    assert contrastive_loss(a, a + 0.01, a + 10.0, margin=1.0).item() == 0.0
    assert contrastive_loss(a, a + 10.0, a + 0.01, margin=1.0).item() > 0.0
    assert contrastive_loss(a[:0], a[:0], a[:0], margin=1.0).item() == 0.0


def test_contrastive_loss_moves_positives_together(make_reasoner, records) -> None:
    policy = make_reasoner(contrastive_weight=1.0)
    triplets = contrastive_triplets(records, range(len(records)), random.Random(0))[:6]
    rows = sorted({i for t in triplets for i in t})
    where = {r: i for i, r in enumerate(rows)}
    opt = torch.optim.Adam(policy.parameters(), lr=3e-3)

    def distances():
        z_hat, mask = policy.prompted_encodings([records[r]["task"] for r in rows], [records[r]["subgraph"] for r in rows])
        emb = slot_embeddings(z_hat, mask)
        pick = lambda k: emb[[where[t[k]] for t in triplets]]  # noqa: E731
        return pick(0), pick(1), pick(2)

    with torch.no_grad():
        a, p, n = distances()
        before_ratio = (slot_distance(a, p) / slot_distance(a, n)).mean().item()
        before_gap = (slot_distance(a, p) - slot_distance(a, n)).mean().item()
    for _ in range(15):
        a, p, n = distances()
        loss = contrastive_loss(a, p, n, margin=5.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        a, p, n = distances()
        after_ratio = (slot_distance(a, p) / slot_distance(a, n)).mean().item()
        after_gap = (slot_distance(a, p) - slot_distance(a, n)).mean().item()
    assert after_gap < before_gap - 1.0  # positives end up closer than negatives by a wider gap
    # Scale-free: the triplet loss may stretch the whole space, but same-plan KGs end up closer to each
    # other relative to their consecutive-step negatives.
    assert after_ratio < 0.8 * before_ratio
