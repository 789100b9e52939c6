"""Matmuls through oneDNN: at inference on weight matrices packed once per model, in training both ways.

PyTorch's CPU ``F.linear`` / ``addmm`` go to MKL's sgemm, which on AMD CPUs runs an AVX2 path: on this
project's development CPU (AMD EPYC with AVX-512) it reaches about half the matmul rate oneDNN reaches on
the same shapes, and for the decoder's few-row matmuls it re-packs the weight on every call. Here the
weights are reordered once into oneDNN's blocked layout (``torch.ops.mkldnn._reorder_linear_weight``) and
each inference matmul is one ``torch.ops.mkldnn._linear_pointwise`` call (figures: docs/RESULTS.md,
"Session 34"); ``train_linear`` is F.linear for training with oneDNN's forward and gradient matmuls. The
arithmetic is the same multiply-adds; the summation order can differ from MKL's in the last bits, so the
tests that guard these paths compare tokens and plans (and gradients to a tolerance), not bits.

Row counts above EXACT_ROWS are padded into a few buckets (``bucket_rows``): oneDNN builds and keeps a
primitive for every distinct shape, and the row counts of the encoder and Ψ follow the KG's text lengths,
so without buckets a serving process grew with every step.

The packed copies live on the module that owns the weights (``owner.__dict__``, dropped with it) and are
rebuilt when a source weight changes in place (its version counter: an optimizer step, ``load_state_dict``).
Where oneDNN is not available (non-x86 CPUs, builds without it), for other dtypes, or with
``DEDER_ONEDNN=0``, the same functions run ``F.linear`` on the dense matrix. ``pack`` is for inference
only: it refuses to run where autograd would need the weights' gradients.
"""

from __future__ import annotations

import os
import platform
import threading
from typing import NamedTuple

import torch
import torch.nn.functional as F


def onednn_enabled() -> bool:
    """oneDNN matmuls on: an x86 CPU build with oneDNN's fused linear and ``DEDER_ONEDNN`` not ``0``."""
    return _AVAILABLE and os.environ.get("DEDER_ONEDNN", "1") != "0"


#: The dtypes packed for oneDNN: fp32, and bf16 (where oneDNN is PyTorch's bf16 matmul already, the
#: packed weight spares the few-row decoder calls their per-call reorder).
_DTYPES = (torch.float32, torch.bfloat16)
#: Rows the packed layout is tuned for (the decoder's m = 7 slots); any row count is valid.
PACK_ROWS = 7
_CACHE_ATTR = "_deder_packed_linear"
# The overloads themselves: calling them skips the packet's per-call overload resolution (~3 µs).
# A build without oneDNN's fused linear has neither; onednn_enabled() is then false.
try:
    _LINEAR = torch.ops.mkldnn._linear_pointwise.default
    _LINEAR_BINARY = torch.ops.mkldnn._linear_pointwise.binary
    _REORDER = torch.ops.mkldnn._reorder_linear_weight.default
except (AttributeError, RuntimeError):
    _LINEAR = _LINEAR_BINARY = _REORDER = None
#: What the build and the CPU allow, fixed for the process (the switch is read per call).
_AVAILABLE = (_REORDER is not None and torch.backends.mkldnn.is_available()
              and platform.machine().lower() in ("x86_64", "amd64"))


class Packed(NamedTuple):
    """One weight matrix (out, in) for inference: the dense matrix (a view of the weights where it can be,
    when the oneDNN copy is the one computed with), its oneDNN copy (or None), a bias."""

    dense: torch.Tensor
    onednn: torch.Tensor | None
    bias: torch.Tensor | None


def _versions(tensors: tuple[torch.Tensor, ...]) -> tuple:
    return tuple((id(t), t._version) for t in tensors)


def pack(owner: torch.nn.Module, name: str, *weights: torch.Tensor, bias: torch.Tensor | None = None,
         transposed: bool = False, rows: slice | None = None) -> Packed:  # fmt: skip
    """The (out, in) matrix of ``weights`` stacked along out (q, k, v as one), packed once and cached on
    ``owner`` under ``name``. ``transposed``: the weights are stored (in, out) (GPT-2's Conv1D); ``rows``:
    only these output rows of the stacked matrix (the values of a q, k, v matrix)."""
    if torch.is_grad_enabled() and any(w.requires_grad for w in weights):
        raise RuntimeError("packed_linear.pack is for inference: call it under torch.no_grad() or inference_mode()")
    cache = owner.__dict__.setdefault(_CACHE_ATTR, {})
    sources = (*weights, *(() if bias is None else (bias,)))
    key = _versions(sources)
    hit = cache.get(name)
    if hit is not None and hit[0] == key:
        return hit[1]
    mats = [w.t() if transposed else w for w in weights]
    with torch.no_grad():
        dense = torch.cat(mats) if len(mats) > 1 else mats[0]
        dense = (dense if rows is None else dense[rows]).detach()
        onednn = None
        if onednn_enabled() and dense.dtype in _DTYPES and dense.device.type == "cpu":
            onednn = _REORDER(dense.contiguous(), PACK_ROWS)  # dense stays a view where it is one (no copy)
        else:
            dense = dense.contiguous()
    packed = Packed(dense, onednn, None if bias is None else bias.detach().contiguous())
    cache[name] = (key, packed)
    return packed


#: Row counts up to this run exactly; above it they are padded up to one of 8 buckets per octave.
EXACT_ROWS = 16


def bucket_rows(m: int) -> int:
    """The row count a oneDNN call of ``m`` rows runs at: ``m`` up to EXACT_ROWS, else ``m`` rounded up to
    a multiple of 2^(bits(m) - 4), at most 1/8 more rows. oneDNN builds (and caches) a primitive, with its
    JIT-compiled kernels, for every distinct shape; without buckets the encoder's and Ψ's row counts, which
    follow the KG's text lengths, gave a new shape or several on every step and the process grew step by
    step (docs/RESULTS.md, "Session 35")."""
    if m <= EXACT_ROWS:
        return m
    step = 1 << (m.bit_length() - 4)
    return -(-m // step) * step


_SCRATCH = threading.local()


def _padded(x2: torch.Tensor, rows: int, slot: str = "x") -> torch.Tensor:
    """``x2`` (m, k) copied into the first m rows of a (rows, k) buffer reused across calls (one per thread,
    slot, width and dtype; grown to the most rows asked). Its rows past m hold finite values of an earlier
    call: rows are independent in a matmul, and those rows of the output are never read."""
    buffers = _SCRATCH.__dict__.setdefault("buffers", {})
    key = (slot, x2.shape[1], x2.dtype, x2.device)
    buf = buffers.get(key)
    if buf is None or buf.shape[0] < rows:
        with torch.inference_mode(False):  # a normal tensor: written both in and outside inference mode
            buf = buffers[key] = torch.zeros(rows, x2.shape[1], dtype=x2.dtype, device=x2.device)
    out = buf[:rows]
    out[: x2.shape[0]].copy_(x2)
    return out


def linear(x: torch.Tensor, w: Packed) -> torch.Tensor:
    """x @ w.T (+ bias) over the last axis of ``x`` (any leading shape)."""
    if w.onednn is not None and x.dtype == w.dense.dtype:
        x2 = x.reshape(-1, x.shape[-1])
        m = x2.shape[0]
        rows = bucket_rows(m)
        if rows == m:
            return _LINEAR(x, w.onednn, w.bias, "none", [None], "")
        out = _LINEAR(_padded(x2, rows), w.onednn, w.bias, "none", [None], "")[:m]
        return out.view(*x.shape[:-1], out.shape[-1])
    return F.linear(x, w.dense, w.bias)


def linear_add(residual: torch.Tensor, x: torch.Tensor, w: Packed) -> torch.Tensor:
    """residual + x @ w.T (+ bias), the residual add fused into the matmul; x and residual are 2-D."""
    if w.onednn is not None and x.dtype == w.dense.dtype == residual.dtype:
        m = x.shape[0]
        rows = bucket_rows(m)
        if rows == m:
            return _LINEAR_BINARY(x, residual, w.onednn, w.bias, "add")
        return _LINEAR_BINARY(_padded(x, rows), _padded(residual, rows, "residual"), w.onednn, w.bias, "add")[:m]
    out = torch.addmm(residual, x, w.dense.t())
    return out if w.bias is None else out.add_(w.bias)


def forget(model: torch.nn.Module) -> None:
    """Drop the packed copies held by ``model`` and its submodules (the next call packs again, reading
    ``DEDER_ONEDNN`` anew)."""
    for module in model.modules():
        module.__dict__.pop(_CACHE_ATTR, None)


class _OneDNNLinear(torch.autograd.Function):
    """x @ W.T (+ b) with oneDNN in the forward pass and for both gradients (training's shapes are large,
    so the dense weight needs no packing): F.linear's gradients. oneDNN is given contiguous operands
    only: on transposed views it can fall to a kernel a hundred times slower."""

    @staticmethod
    def forward(ctx, x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None) -> torch.Tensor:
        x = x.contiguous()
        ctx.save_for_backward(x, weight)
        ctx.has_bias = bias is not None
        return _LINEAR(x, weight.contiguous(), bias, "none", [None], "")

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        x, weight = ctx.saved_tensors
        g = grad.reshape(-1, grad.shape[-1]).contiguous()
        grad_x = grad_w = grad_b = None
        if ctx.needs_input_grad[0]:  # dL/dx = g @ W: a linear whose weight is W.T
            grad_x = _LINEAR(g, weight.t().contiguous(), None, "none", [None], "").view(x.shape)
        if ctx.needs_input_grad[1]:  # dL/dW = g.T @ x
            grad_w = _LINEAR(g.t().contiguous(), x.reshape(-1, x.shape[-1]).t().contiguous(), None, "none", [None], "")
        if ctx.has_bias and ctx.needs_input_grad[2]:
            grad_b = g.sum(0)
        return grad_x, grad_w, grad_b


def train_linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
    """``F.linear(x, weight, bias)`` for training: differentiable, through oneDNN where it is enabled and
    autocast is not (under autocast F.linear runs in its lower precision, as every other matmul does)."""
    if (onednn_enabled() and x.dtype == weight.dtype == torch.float32 and x.device.type == "cpu"
            and not torch.is_autocast_enabled("cpu")):
        return _OneDNNLinear.apply(x, weight, bias)
    return F.linear(x, weight, bias)
