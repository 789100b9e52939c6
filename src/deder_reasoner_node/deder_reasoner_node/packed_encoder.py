"""Φ_Enc for the m slots of a step in one packed sequence: the graph text is encoded once.

Plain prompt tuning gives each slot its own copy of the text, ``[θ_Pre(i); x; θ_Pos(i)]``, so the
encoder processes m (2P + L) tokens. Here a step is one sequence ``[x; θ_Pre(0); θ_Pos(0); ...;
θ_Pre(m-1); θ_Pos(m-1)]`` of L + 2mP tokens with a block mask: text tokens attend to the text only, the
prompt tokens of slot i attend to the text and to slot i's own prompts. Each token keeps the position
it has in its slot's ``[θ_Pre; x; θ_Pos]`` layout for T5's relative position bias, and slot i's
encoding is read back in that layout, so Ψ and the decoder see the usual (B, m, 2P + L, d) tensor.
The text representation is thereby shared by all slots (the query-specific part lives in the prompt
outputs, θ_Dec and Ψ), which is the KV reuse the m slots allow: for m = 7, P = 20, L = 80 it encodes
360 tokens instead of 840.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from deder_pretrained.packed_linear import linear, linear_add, pack, train_linear
from transformers import T5ForConditionalGeneration


def t5_encoder_layers(backbone: T5ForConditionalGeneration, hidden: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    """T5's encoder blocks + final norm on ``hidden`` (N, S, d) with a full additive ``bias`` (N, H, S, S).

    At inference (no autograd) the matmuls run on matrices packed once (``packed_linear``)."""
    heads = backbone.config.num_heads
    n, s, _ = hidden.shape
    infer = not torch.is_grad_enabled()

    def norm(ln: torch.nn.Module, x: torch.Tensor) -> torch.Tensor:
        return F.rms_norm(x, (x.shape[-1],), ln.weight, ln.variance_epsilon)  # = T5LayerNorm, one kernel

    for i, block in enumerate(backbone.encoder.block):
        sa, ff = block.layer[0], block.layer[1]
        h = norm(sa.layer_norm, hidden)
        att, dense = sa.SelfAttention, ff.DenseReluDense
        if infer:
            qkv = linear(h, pack(backbone, f"enc{i}.qkv", att.q.weight, att.k.weight, att.v.weight))
        else:  # one matmul for the three; oneDNN's in both directions (packed_linear.train_linear)
            qkv = train_linear(h, torch.cat([att.q.weight, att.k.weight, att.v.weight]))
        q, k, v = (x.view(n, s, heads, -1).transpose(1, 2) for x in qkv.split(att.q.weight.shape[0], dim=-1))
        scale = float(getattr(att, "scaling", 1.0) or 1.0)
        o = F.scaled_dot_product_attention(q, k, v, attn_mask=bias, scale=scale).transpose(1, 2).reshape(n * s, -1)
        if infer and hasattr(dense, "wi"):
            hidden = linear_add(hidden.reshape(n * s, -1), o, pack(backbone, f"enc{i}.o", att.o.weight))
            h = dense.act(linear(norm(ff.layer_norm, hidden), pack(backbone, f"enc{i}.wi", dense.wi.weight)))
            hidden = linear_add(hidden, h, pack(backbone, f"enc{i}.wo", dense.wo.weight)).view(n, s, -1)
        elif hasattr(dense, "wi") and not (dense.training and dense.dropout.p > 0):
            hidden = hidden + train_linear(o.view(n, s, -1), att.o.weight)
            hidden = hidden + train_linear(dense.act(train_linear(norm(ff.layer_norm, hidden), dense.wi.weight)), dense.wo.weight)
        else:  # another feed-forward variant (gated), or one with dropout in training: its module
            hidden = hidden + train_linear(o.view(n, s, -1), att.o.weight)
            hidden = hidden + dense(norm(ff.layer_norm, hidden))
    return norm(backbone.encoder.final_layer_norm, hidden)


def packed_layout(lengths: list[int], m: int, p: int, device: torch.device) -> dict[str, torch.Tensor]:
    """Index tensors of the packed sequences of a batch of steps with text lengths ``lengths``.

    Returns ``src`` (B, S) which text token (or -1 for prompts), ``vpos`` (B, S) the position in the
    slot layout, ``group`` (B, S) -1 for text / slot index for prompts / -2 for padding, ``gather``
    (B, m, 2P + Lmax) where each slot-layout position lives in the packed sequence, ``mask`` (B, m, T).
    """
    b, longest = len(lengths), max(lengths)
    s = longest + 2 * m * p
    t = 2 * p + longest
    src = torch.full((b, s), -1, dtype=torch.long)
    vpos = torch.zeros((b, s), dtype=torch.long)
    group = torch.full((b, s), -2, dtype=torch.long)
    gather = torch.zeros((b, m, t), dtype=torch.long)
    mask = torch.zeros((b, m, t), dtype=torch.bool)
    ar = torch.arange(p)
    for row, length in enumerate(lengths):
        src[row, :length] = torch.arange(length)
        vpos[row, :length] = p + torch.arange(length)
        group[row, :length] = -1
        for i in range(m):
            pre = length + 2 * p * i  # packed start of slot i's prefix; its postfix follows
            vpos[row, pre : pre + p] = ar
            vpos[row, pre + p : pre + 2 * p] = p + length + ar
            group[row, pre : pre + 2 * p] = i
            gather[row, i, :p] = pre + ar
            gather[row, i, p : p + length] = torch.arange(length)
            gather[row, i, p + length : 2 * p + length] = pre + p + ar
            mask[row, i, : 2 * p + length] = True
    return {k: v.to(device) for k, v in dict(src=src, vpos=vpos, group=group, gather=gather, mask=mask).items()}


class _BucketLookup(torch.autograd.Function):
    """``weight[buckets]`` whose backward sums the gradient into the buckets with one ``index_add_``:
    the same gradient as ``F.embedding``'s, whose CPU backward is several times slower over the
    B x S x S positions of a packed batch (a few buckets, hundreds of thousands of indices)."""

    @staticmethod
    def forward(ctx, weight: torch.Tensor, buckets: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(buckets)
        ctx.rows = weight.shape[0]
        return weight[buckets]

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> tuple[torch.Tensor, None]:
        (buckets,) = ctx.saved_tensors
        out = grad.new_zeros(ctx.rows, grad.shape[-1])
        return out.index_add_(0, buckets.reshape(-1), grad.reshape(-1, grad.shape[-1])), None


def _distance_buckets(att: torch.nn.Module, span: int, device: torch.device) -> torch.Tensor:
    """T5's bucket of every key - query distance in [-span, span] (index: distance + span), computed once
    per span (``_relative_position_bucket`` is elementwise, so a lookup gives the same integers as calling
    it over the S x S distances, without its logarithms)."""
    cache = att.__dict__.setdefault("_deder_distance_buckets", {})
    key = (span, str(device), att.relative_attention_num_buckets, att.relative_attention_max_distance)
    if key not in cache:
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        cache[key] = att._relative_position_bucket(
            torch.arange(-span, span + 1, device=device), bidirectional=True,
            num_buckets=att.relative_attention_num_buckets, max_distance=att.relative_attention_max_distance,
        )  # fmt: skip
    return cache[key]


def packed_bias(backbone: T5ForConditionalGeneration, layout: dict[str, torch.Tensor]) -> torch.Tensor:
    """Relative position bias in slot-layout positions + the block mask -> (B, H, S, S)."""
    att = backbone.encoder.block[0].layer[0].SelfAttention
    vpos, group = layout["vpos"], layout["group"]
    rel = vpos[:, None, :] - vpos[:, :, None]  # (B, S_q, S_k): key position - query position
    span = 1 << max(1, int(vpos.max())).bit_length()  # a power of two: few tables over a run
    buckets = _distance_buckets(att, span, vpos.device)[rel + span]
    gq, gk = group[:, :, None], group[:, None, :]
    allowed = (gk != -2) & ((gk == -1) | (gk == gq))  # text sees text; slot i sees text + slot i
    allowed = allowed | torch.eye(group.shape[1], dtype=torch.bool, device=group.device)  # padding: itself
    bias = _BucketLookup.apply(att.relative_attention_bias.weight, buckets).permute(0, 3, 1, 2)  # (B, H, S, S)
    return bias + torch.zeros(allowed.shape, dtype=bias.dtype, device=bias.device).masked_fill(
        ~allowed, torch.finfo(bias.dtype).min)[:, None]  # any float dtype (a Python-scalar where() is float32)


def block_bias(backbone: T5ForConditionalGeneration, lengths: list[int], m: int, p: int,
               device: torch.device) -> torch.Tensor:
    """:func:`packed_bias` of ``packed_layout(lengths, m, p)`` at inference, built block by block: the bias
    of a run of consecutive slot-layout positions against another is a Toeplitz block of one head's
    per-distance values, copied out of a strided window view (padding, all at position 0, sees the text
    and itself); the blocks the mask forbids are left at the dtype's minimum (what ``bias + min`` rounds to). The same tensor, bit for bit (tested), without
    gathering over the S x S positions (several ms a step at the tiny size's S of 400-500)."""
    att = backbone.encoder.block[0].layer[0].SelfAttention
    weight = att.relative_attention_bias.weight
    longest = max(lengths)
    s, positions = longest + 2 * m * p, 2 * p + longest
    span = 1 << max(1, positions - 1).bit_length()
    vals = weight.t()[:, _distance_buckets(att, span, device)].contiguous()  # (H, 2*span+1): distance d at d + span
    out = torch.full((len(lengths), vals.shape[0], s, s), torch.finfo(weight.dtype).min, dtype=weight.dtype,
                     device=device)
    windows: dict[int, torch.Tensor] = {}  # width -> (H, K - width + 1, width): windows[n][:, c, j] = vals[:, c + j]

    def put(row: int, query: tuple[int, int, int], key: tuple[int, int, int]) -> None:
        (qs, qv, nq), (ks, kv, nk) = query, key  # packed start, slot-layout position of the first, length
        if nq and nk:
            window = windows.setdefault(nk, vals.unfold(1, nk, 1))
            rows = span + kv - qv - torch.arange(nq, device=device)  # query i: distances kv - qv - i + j
            out[row, :, qs:qs + nq, ks:ks + nk] = window.index_select(1, rows)

    for row, length in enumerate(lengths):
        text = (0, p, length)
        put(row, text, text)  # text sees text
        for i in range(m):  # slot i sees the text and its own prefix and postfix
            pre = (length + 2 * p * i, 0, p)
            post = (length + 2 * p * i + p, p + length, p)
            for query in (pre, post):
                for key in (text, pre, post):
                    put(row, query, key)
        pad = torch.arange(length + 2 * m * p, s, device=device)  # every padding position sits at 0
        out[row, :, pad, :length] = vals[:, None, span + p:span + p + length]  # padding sees the text
        out[row, :, pad, pad] = vals[:, span, None]  # and itself (distance 0)
    return out


#: Layouts (with their (B, H, S, S) biases, megabytes each at S in the hundreds) kept at inference.
LAYOUT_CACHE = 4


def _layout_and_bias(backbone, lengths: tuple[int, ...], m: int, p: int, device) -> dict[str, torch.Tensor]:
    """Layout + bias, memoised at inference: consecutive steps mostly repeat a text length."""
    weight = backbone.encoder.block[0].layer[0].SelfAttention.relative_attention_bias.weight
    if torch.is_grad_enabled() and weight.requires_grad:  # training: the bias must stay in the graph
        layout = packed_layout(list(lengths), m, p, device)
        return {**layout, "bias": packed_bias(backbone, layout)}
    # Kept on the model itself (dies with it); the weight's version changes on any in-place update.
    cache = backbone.__dict__.setdefault("_deder_packed_cache", {})
    key = (weight._version, weight.dtype, lengths, m, p, str(device))
    if key not in cache:
        if len(cache) >= LAYOUT_CACHE:
            cache.pop(next(iter(cache)))
        layout = packed_layout(list(lengths), m, p, device)
        cache[key] = {**layout, "bias": block_bias(backbone, list(lengths), m, p, device)}
    return cache[key]


def packed_encode(
    backbone: T5ForConditionalGeneration, text: torch.Tensor, lengths: list[int],
    prefix: torch.Tensor, postfix: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """Encode B steps' text (B, Lmax, d) with all m slots' prompts -> z (B, m, 2P+Lmax, d), mask (B, m, T)."""
    b, m, p = text.shape[0], prefix.shape[0], prefix.shape[1]
    layout = _layout_and_bias(backbone, tuple(lengths), m, p, text.device)
    prompts = torch.cat([prefix, postfix], dim=1).reshape(1, 2 * m * p, -1).expand(b, -1, -1)  # slot-major
    rows = []
    for row, length in enumerate(lengths):
        pad = text.new_zeros(max(lengths) - length, text.shape[-1])
        rows.append(torch.cat([text[row, :length], prompts[row], pad], dim=0))
    packed = torch.stack(rows)  # (B, S, d)
    hidden = t5_encoder_layers(backbone, packed, layout["bias"])
    idx = layout["gather"].flatten(1)  # (B, m*T)
    z = hidden.gather(1, idx[..., None].expand(-1, -1, hidden.shape[-1])).view(b, m, -1, hidden.shape[-1])
    return z, layout["mask"]
