"""The arithmetic floor of one policy step: its matmuls, each at this CPU's sustained rate for its shape.

``matmul_calls(fn)`` runs ``fn`` once under a dispatch mode that records every matmul-like ATen call with
its shapes (a linear, ATen's or oneDNN's on a packed weight, ``mm``, ``addmm``, ``bmm``, ``baddbmm``,
scaled dot-product attention) and its multiply-adds. ``floor_report(calls)`` then times each distinct shape alone in a tight loop, with the
fastest kernel this build has for it (MKL's ``mm`` or oneDNN on a packed weight for a linear), and sums
count x that time: what the step would cost if it were nothing but its matmuls, back to back, at the
rate the CPU sustains on those shapes. Everything else — elementwise ops, norms, softmax outside the
attention kernel, Python, dispatch — is what the measured step spends above it.
"""

from __future__ import annotations

import functools
import time
from collections import Counter
from collections.abc import Callable

import torch
from deder_pretrained.packed_linear import linear, pack
from torch.utils._python_dispatch import TorchDispatchMode

aten = torch.ops.aten
# Attention as the dispatch mode sees it (the public op, or the CPU kernel where it is decomposed).
_ATTENTION = {aten.scaled_dot_product_attention.default}
if hasattr(aten, "_scaled_dot_product_flash_attention_for_cpu"):
    _ATTENTION.add(aten._scaled_dot_product_flash_attention_for_cpu.default)
# A linear as one op: ATen's, or oneDNN's on a packed weight (deder_pretrained.packed_linear).
_LINEARS = {aten.linear.default}
_ONEDNN_BINARY = None
try:
    _LINEARS |= {torch.ops.mkldnn._linear_pointwise.default, torch.ops.mkldnn._linear_pointwise.binary}
    _ONEDNN_BINARY = torch.ops.mkldnn._linear_pointwise.binary
except (AttributeError, RuntimeError):
    pass


def _key(func, args) -> tuple | None:
    """(kind, shape...) of one matmul-like call, or None for any other op."""
    if func in _LINEARS:  # x (..., K), weight (N, K); oneDNN's binary form takes the residual second
        x, w = args[0], args[2 if func is _ONEDNN_BINARY else 1]
        return ("mm", x.numel() // x.shape[-1], x.shape[-1], w.shape[0])
    if func in (aten.mm.default, aten.addmm.default):
        a, b = (args[0], args[1]) if func is aten.mm.default else (args[1], args[2])
        return ("mm", a.shape[0], a.shape[1], b.shape[1])
    if func in (aten.bmm.default, aten.baddbmm.default):
        a, b = (args[0], args[1]) if func is aten.bmm.default else (args[1], args[2])
        return ("bmm", a.shape[0], a.shape[1], a.shape[2], b.shape[2])
    if func in _ATTENTION:
        q, k = args[0], args[1]  # (..., Lq, d), (..., Lk, d)
        lead = q.numel() // (q.shape[-2] * q.shape[-1])
        return ("attention", lead, 1, q.shape[-2], k.shape[-2], q.shape[-1])
    return None


_OWNER = torch.nn.Module()  # holds the packed copies of the timed shapes


def macs(key: tuple) -> int:
    """Multiply-adds of one call."""
    kind, *s = key
    if kind == "mm":
        return s[0] * s[1] * s[2]
    if kind == "bmm":
        return s[0] * s[1] * s[2] * s[3]
    b, h, lq, lk, d = s
    return 2 * b * h * lq * lk * d  # q k^T and the weighted sum of v


class _Recorder(TorchDispatchMode):
    def __init__(self) -> None:
        super().__init__()
        self.calls: Counter = Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        key = _key(func, args)
        if key is not None:
            self.calls[key] += 1
        return func(*args, **(kwargs or {}))


def matmul_calls(fn: Callable[[], object]) -> Counter:
    """Every matmul-like call ``fn`` makes, with its count."""
    with _Recorder() as recorder:
        fn()
    return recorder.calls


def _best_seconds(fn: Callable[[], object], budget_s: float = 0.05) -> float:
    """Median-of-runs seconds per call of ``fn`` in a tight loop (warmed)."""
    for _ in range(5):
        fn()
    runs = []
    deadline = time.perf_counter() + budget_s
    while len(runs) < 7 or time.perf_counter() < deadline:
        t0 = time.perf_counter()
        for _ in range(10):
            fn()
        runs.append((time.perf_counter() - t0) / 10)
        if len(runs) >= 200:
            break
    return sorted(runs)[len(runs) // 2]


@functools.cache
@torch.no_grad()  # not inference mode: packed_linear keys its copies on the weights' version counters
def shape_seconds(key: tuple) -> float:
    """Seconds per call of one matmul shape with the fastest kernel this build has for it."""
    kind, *s = key
    if kind == "mm":
        m, k, n = s
        x, w = torch.randn(m, k), torch.randn(n, k)
        packed = pack(_OWNER, f"{m}x{k}x{n}", w)  # oneDNN's packed copy where this build has it
        options = [lambda: torch.mm(x, w.t())] + ([lambda: linear(x, packed)] if packed.onednn is not None else [])
        return min(_best_seconds(f) for f in options)
    if kind == "bmm":
        b, m, k, n = s
        x, y = torch.randn(b, m, k), torch.randn(b, k, n)
        return _best_seconds(lambda: torch.bmm(x, y))
    b, h, lq, lk, d = s
    q, k, v = torch.randn(b * h, 1, lq, d), torch.randn(b * h, 1, lk, d), torch.randn(b * h, 1, lk, d)
    return _best_seconds(lambda: torch.nn.functional.scaled_dot_product_attention(q, k, v))


def floor_report(calls: Counter) -> dict:
    """Multiply-adds, the floor (ms) and the sustained rate over the step's matmuls."""
    total_macs = sum(macs(k) * n for k, n in calls.items())
    seconds = sum(shape_seconds(k) * n for k, n in calls.items())
    return {"calls": sum(calls.values()), "shapes": len(calls), "mmacs": total_macs / 1e6,
            "floor_ms": seconds * 1e3, "gflops": 2 * total_macs / seconds / 1e9 if seconds else 0.0}
