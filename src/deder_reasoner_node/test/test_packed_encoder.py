"""The packed single-step encoder: the same T5 arithmetic, text encoded once, slots kept apart."""

import torch
from deder_reasoner_node.packed_encoder import t5_encoder_layers


def test_encoder_layers_match_hf_t5(make_reasoner, tokenizer, records) -> None:
    backbone = make_reasoner().backbone.eval()
    ids = torch.tensor([tokenizer(records[0]["subgraph"], add_special_tokens=False)["input_ids"]])
    with torch.no_grad():
        ref = backbone.encoder(input_ids=ids).last_hidden_state
        att = backbone.encoder.block[0].layer[0].SelfAttention
        bias = att.compute_bias(ids.shape[1], ids.shape[1])
        ours = t5_encoder_layers(backbone, backbone.get_input_embeddings()(ids), bias)
    torch.testing.assert_close(ours, ref, atol=1e-5, rtol=1e-4)


def test_slots_share_the_text_and_never_see_each_others_prompts(make_reasoner, records) -> None:
    policy = make_reasoner(psi="none").eval()
    row = records[3]
    with torch.no_grad():
        z, mask = policy.prompted_encodings([row["task"]], [row["subgraph"]])
        p, n_text = policy.config.prompt_length, int(mask[0, 0].sum()) - 2 * policy.config.prompt_length
        text = z[0, :, p : p + n_text]  # (m, L, d)
        assert torch.equal(text, text[:1].expand_as(text))  # one encoding of the graph for all slots
        policy.postfix[5] += 1.0  # perturb slot 5's prompts only
        z2, _ = policy.prompted_encodings([row["task"]], [row["subgraph"]])
    changed = [(z2[0, i] - z[0, i]).abs().max().item() > 1e-6 for i in range(policy.config.m)]
    assert changed == [i == 5 for i in range(policy.config.m)]


def test_packed_and_per_slot_layouts_agree_on_shapes_and_padding(make_reasoner, records) -> None:
    packed, copied = make_reasoner(), make_reasoner(shared_graph=False)
    rows = [records[0], records[7]]
    with torch.no_grad():
        z_a, m_a = packed.prompted_encodings([r["task"] for r in rows], [r["subgraph"] for r in rows])
        z_b, m_b = copied.prompted_encodings([r["task"] for r in rows], [r["subgraph"] for r in rows])
    assert z_a.shape == z_b.shape and torch.equal(m_a, m_b)


def test_the_packed_bias_has_the_embedding_gradient(make_reasoner) -> None:
    """The bucket lookup's index_add backward gives the relative-position weights F.embedding's gradient."""
    from deder_reasoner_node.packed_encoder import packed_bias, packed_layout

    backbone = make_reasoner().backbone
    att = backbone.encoder.block[0].layer[0].SelfAttention
    weight = att.relative_attention_bias.weight
    layout = packed_layout([9, 5, 12], m=3, p=2, device=weight.device)
    upstream = torch.randn(packed_bias(backbone, layout).shape)
    weight.grad = None
    (packed_bias(backbone, layout) * upstream).sum().backward()
    ours = weight.grad.clone()
    vpos = layout["vpos"]
    buckets = att._relative_position_bucket(vpos[:, None, :] - vpos[:, :, None], bidirectional=True,
                                            num_buckets=att.relative_attention_num_buckets,
                                            max_distance=att.relative_attention_max_distance)
    weight.grad = None
    (torch.nn.functional.embedding(buckets, weight).permute(0, 3, 1, 2) * upstream).sum().backward()
    assert ours.abs().sum() > 0
    torch.testing.assert_close(ours, weight.grad, atol=1e-4, rtol=1e-5)


def test_the_block_built_bias_is_the_packed_bias_bit_for_bit(make_reasoner) -> None:
    """``block_bias`` (inference) against ``packed_bias`` (the definition, also training's) on one row and
    on batches with padding, at float32 and bfloat16; against the bucket formula itself too, so the
    per-distance table cannot drift from T5's ``_relative_position_bucket``."""
    from deder_reasoner_node.packed_encoder import block_bias, packed_bias, packed_layout

    backbone = make_reasoner().backbone.eval()
    att = backbone.encoder.block[0].layer[0].SelfAttention
    for dtype in (torch.float32, torch.bfloat16):
        backbone.to(dtype)
        for lengths, m, p in (([37], 7, 4), ([3, 40, 17], 7, 4), ([1], 1, 1), ([120, 2], 3, 5)):
            layout = packed_layout(lengths, m, p, "cpu")
            with torch.inference_mode():
                ours = block_bias(backbone, lengths, m, p, "cpu")
            assert torch.equal(ours, packed_bias(backbone, layout)), (dtype, lengths)
            vpos = layout["vpos"]
            buckets = att._relative_position_bucket(
                vpos[:, None, :] - vpos[:, :, None], bidirectional=True,
                num_buckets=att.relative_attention_num_buckets, max_distance=att.relative_attention_max_distance)
            text = slice(0, lengths[0])  # the first row's text block, allowed everywhere
            expected = att.relative_attention_bias.weight[buckets[0, text, text]].permute(2, 0, 1)
            assert torch.equal(ours[0, :, text, text], expected)
    backbone.float()
