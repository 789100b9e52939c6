"""Φ_R: prompt pools, Ψ wiring, single-step vs Iterative, batching, gradients."""

import pytest
import torch
from deder_msgs_py.prompts import QUERIES
from deder_reasoner_node.configuration_reasoner import ReasonerConfig
from deder_reasoner_node.losses import contrastive_loss, rationale_loss, slot_embeddings


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="psi"):
        ReasonerConfig(psi="bogus")
    with pytest.raises(ValueError, match="prompt_length"):
        ReasonerConfig(prompt_length=0)
    with pytest.raises(ValueError, match="mode"):
        ReasonerConfig(mode="parallel")
    with pytest.raises(ValueError, match="unknown fields"):
        ReasonerConfig.from_dict({"m": 7, "temperature": 1.0})


def test_prefix_prompts_start_from_the_query_embeddings(make_reasoner, tokenizer) -> None:
    policy = make_reasoner()
    embed = policy.backbone.get_input_embeddings()
    for i, query in enumerate(QUERIES):
        ids = tokenizer(query, add_special_tokens=False)["input_ids"]
        expected = embed(torch.tensor(ids[: policy.config.prompt_length]))
        torch.testing.assert_close(policy.prefix[i, : len(expected)], expected)


def test_gradients_reach_every_prompt_pool(make_reasoner, records) -> None:
    policy = make_reasoner(contrastive_weight=1.0)
    rows = records[:3]
    z_hat, mask = policy.prompted_encodings([r["task"] for r in rows], [r["subgraph"] for r in rows])
    l_rtn = rationale_loss(policy.rationale_log_likelihood(z_hat, mask, [r["rationales"] for r in rows]))
    emb = slot_embeddings(z_hat, mask)
    (l_rtn + contrastive_loss(emb[:1], emb[1:2], emb[2:3], margin=100.0)).backward()
    for name in ("prefix", "postfix", "decoder_prompt"):
        grad = getattr(policy, name).grad
        assert grad is not None, name
        per_slot = grad.abs().flatten(1).sum(1)  # (m,)
        assert (per_slot > 0).all(), f"{name}: slots without gradient {per_slot.tolist()}"
    for name, p in policy.psi.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, f"Ψ parameter {name} got no gradient"


def test_single_step_and_iterative_give_rationales_of_the_same_form(make_reasoner, records) -> None:
    single = make_reasoner(trained=True)
    iterative = make_reasoner(mode="iterative")
    iterative.load_state_dict(single.state_dict())  # same weights: only the mode differs
    row = records[2]
    out_s, out_i = single.generate(row["task"], row["subgraph"]), iterative.generate(row["task"], row["subgraph"])
    for out in (out_s, out_i):
        assert isinstance(out, list) and len(out) == len(QUERIES)
        assert all(isinstance(r, str) for r in out)
        assert all(len(single.tokenizer(r, add_special_tokens=False)["input_ids"]) <= 6 for r in out)
    assert all(out_s) and any(out_i)  # real words, not the empty output of an untrained model


def test_batched_generation_matches_one_step_at_a_time(make_reasoner, records) -> None:
    """Padding (θ_Pos placed after each row's own text) must not change any step's rationales."""
    policy = make_reasoner(trained=True)
    rows = [records[0], records[5], records[9]]  # different subgraph lengths -> padded batch
    assert len({len(r["subgraph"]) for r in rows}) > 1
    batched = policy.generate_batch([r["task"] for r in rows], [r["subgraph"] for r in rows])
    z_b, m_b = policy.prompted_encodings([r["task"] for r in rows], [r["subgraph"] for r in rows])
    assert all(all(rs) for rs in batched)
    for i, row in enumerate(rows):
        assert batched[i] == policy.generate(row["task"], row["subgraph"])
        z_1, m_1 = policy.prompted_encodings([row["task"]], [row["subgraph"]])
        n = int(m_1.sum(-1).max())
        torch.testing.assert_close(z_b[i, :, :n], z_1[0, :, :n], atol=1e-5, rtol=1e-4)


def test_generation_past_the_chunk_size_sorts_by_length_and_keeps_the_order(make_reasoner, records, monkeypatch) -> None:
    """Over GENERATE_CHUNK steps the batch is decoded in length-sorted chunks; every step still gets the
    rationales it gets alone, in the order given."""
    import deder_reasoner_node.modeling_reasoner as modeling

    policy = make_reasoner(trained=True)
    rows = [records[i % len(records)] for i in (9, 0, 5, 3, 9, 1, 7)]
    whole = policy.generate_batch([r["task"] for r in rows], [r["subgraph"] for r in rows])
    calls: list[int] = []
    inner = modeling.ReasoningPolicy.prompted_encodings

    def counting(self, tasks, *args, **kwargs):
        calls.append(len(tasks))
        return inner(self, tasks, *args, **kwargs)

    monkeypatch.setattr(modeling, "GENERATE_CHUNK", 3)
    monkeypatch.setattr(modeling.ReasoningPolicy, "prompted_encodings", counting)
    chunked = policy.generate_batch([r["task"] for r in rows], [r["subgraph"] for r in rows])
    assert calls == [3, 3, 1]
    assert chunked == whole == [policy.generate(r["task"], r["subgraph"]) for r in rows]


def test_psi_ablations_are_switches_of_the_same_parameters(make_reasoner) -> None:
    names = {v: {n for n, _ in make_reasoner(psi=v).psi.named_parameters()} for v in ("causal_gated", "causal", "gated", "none", "plain")}
    assert names["none"] == set()
    assert names["causal"] | names["gated"] == names["causal_gated"]
    assert names["plain"] and not names["plain"] & names["causal_gated"]


def test_slot_length_groups_cut_where_padding_costs_more_than_a_call() -> None:
    from deder_reasoner_node.modeling_reasoner import slot_length_groups

    lengths = [8, 11, 9, 5, 7, 3, 2]
    assert slot_length_groups(lengths, rows=8, prompt_length=8, call_positions=10**9) == [[6, 5, 3, 4, 0, 2, 1]]
    groups = slot_length_groups(lengths, rows=8, prompt_length=8, call_positions=0)
    assert groups == [[6], [5], [3], [4], [0], [2], [1]]  # free calls: no padding at all
    middle = slot_length_groups(lengths, rows=8, prompt_length=8)
    assert sorted(s for g in middle for s in g) == list(range(7)) and 1 < len(middle) < 7


def test_grouped_teacher_forcing_gives_the_one_call_losses_and_gradients(make_reasoner, records) -> None:
    """The throughput change (slots decoded in length groups) keeps L_Rtn and its gradients: compared with
    the one padded call, and with every rationale decoded alone (no padding at all)."""
    policy = make_reasoner()
    rows = records[:4]
    texts = [r["rationales"] for r in rows]

    def loss_and_grads(call_positions):
        policy.zero_grad(set_to_none=True)
        z_hat, mask = policy.prompted_encodings([r["task"] for r in rows], [r["subgraph"] for r in rows])
        ll = policy.rationale_log_likelihood(z_hat, mask, texts, call_positions=call_positions)
        rationale_loss(ll).backward()
        return ll.detach(), {n: p.grad.clone() for n, p in policy.named_parameters() if p.grad is not None}

    one_ll, one_grads = loss_and_grads(10**9)
    grouped_ll, grouped_grads = loss_and_grads(0)  # every slot its own call: the most regrouping
    torch.testing.assert_close(grouped_ll, one_ll, atol=1e-4, rtol=0)
    assert one_grads.keys() == grouped_grads.keys()
    for name, grad in one_grads.items():
        torch.testing.assert_close(grouped_grads[name], grad, atol=1e-4, rtol=1e-4)
    with torch.no_grad():  # each (step, slot) on its own
        z_hat, mask = policy.prompted_encodings([r["task"] for r in rows], [r["subgraph"] for r in rows])
        for b in range(len(rows)):
            for i in range(policy.config.m):
                others = [[texts[b][i]] * policy.config.m]
                alone = policy.rationale_log_likelihood(z_hat[b : b + 1], mask[b : b + 1], others)[0, i]
                assert abs(float(alone) - float(one_ll[b, i])) < 1e-4


def test_ground_task_switch_changes_the_encoder_input_and_survives_save(make_reasoner, records, tmp_path) -> None:
    """ReasonerConfig.ground_task: the task's types follow it in Φ_R's encoder input (so the encodings
    differ for a task that names a type), old configs without the field load as False, and the switch
    survives save/load."""
    with pytest.raises(ValueError, match="ground_task"):
        ReasonerConfig(ground_task="yes")
    assert ReasonerConfig.from_dict({"m": 7}).ground_task is False
    plain, grounded = make_reasoner(), make_reasoner(ground_task=True)
    grounded.load_state_dict(plain.state_dict())
    task, g = "put the apple in the fridge", records[0]["subgraph"]
    z_plain, _ = plain.eval().prompted_encodings([task], [g])
    z_ground, _ = grounded.eval().prompted_encodings([task], [g])
    assert z_plain.shape != z_ground.shape or not torch.allclose(z_plain, z_ground)
    # grounded: exactly the plain input of the task followed by its types
    assert torch.allclose(z_ground, plain.prompted_encodings([f"{task} objects: Apple Fridge"], [g])[0])
    grounded.save_pretrained(tmp_path / "r")
    assert type(grounded).from_pretrained(tmp_path / "r").config.ground_task is True


def test_a_calls_decoding_budget_leaves_the_config_alone(make_reasoner, records) -> None:
    """generate(max_new_tokens=k) decodes as a policy whose config says k, without changing the config."""
    policy, short = make_reasoner(trained=True), make_reasoner(trained=True, max_new_tokens=2)
    row = records[0]
    assert policy.generate(row["task"], row["subgraph"], max_new_tokens=2) == short.generate(row["task"], row["subgraph"])
    assert policy.config.max_new_tokens == 6
    with pytest.raises(ValueError, match="max_new_tokens"):
        policy.generate(row["task"], row["subgraph"], max_new_tokens=0)
