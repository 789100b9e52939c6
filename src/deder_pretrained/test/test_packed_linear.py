"""packed_linear: oneDNN inference matmuls on weights packed once, and the dense path they fall back to."""

import pytest
import torch
import torch.nn.functional as F
from deder_pretrained.packed_linear import forget, linear, linear_add, pack

from deder_pretrained import packed_linear


@pytest.fixture
def layer():
    torch.manual_seed(0)
    return torch.nn.Linear(48, 96)


@pytest.mark.parametrize("enabled", ["1", "0"])
def test_packed_matmuls_compute_the_dense_linear(layer, monkeypatch, enabled) -> None:
    monkeypatch.setenv("DEDER_ONEDNN", enabled)
    x = torch.randn(5, 7, 48)
    with torch.inference_mode():
        w = pack(layer, "w", layer.weight, bias=layer.bias)
        assert (w.onednn is not None) == (enabled == "1" and packed_linear.onednn_enabled())
        torch.testing.assert_close(linear(x, w), F.linear(x, layer.weight, layer.bias), atol=1e-5, rtol=1e-5)
        residual, flat = torch.randn(35, 96), x.reshape(35, 48)
        torch.testing.assert_close(linear_add(residual, flat, w), residual + F.linear(flat, layer.weight, layer.bias),
                                   atol=1e-5, rtol=1e-5)


def test_stacked_transposed_and_row_sliced_matrices(layer) -> None:
    """q, k, v stacked as one matrix; GPT-2's (in, out) Conv1D layout; only the value rows of a qkv matrix."""
    a, b = torch.randn(16, 48), torch.randn(24, 48)
    x = torch.randn(3, 48)
    with torch.no_grad():
        torch.testing.assert_close(linear(x, pack(layer, "ab", a, b)), x @ torch.cat([a, b]).t(), atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(linear(x, pack(layer, "conv", a.t().contiguous(), transposed=True)), x @ a.t(),
                                   atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(linear(x, pack(layer, "v", a, b, rows=slice(16, 40))), x @ b.t(), atol=1e-5, rtol=1e-5)


def test_a_weight_changed_in_place_is_packed_again(layer) -> None:
    x = torch.randn(4, 48)
    with torch.no_grad():
        first = pack(layer, "w", layer.weight)
        assert pack(layer, "w", layer.weight) is first  # cached
        layer.weight.mul_(2.0)  # an optimizer step or load_state_dict writes in place
        second = pack(layer, "w", layer.weight)
        assert second is not first
        torch.testing.assert_close(linear(x, second), F.linear(x, layer.weight), atol=1e-5, rtol=1e-5)
        forget(layer)
        assert pack(layer, "w", layer.weight) is not second


def test_packing_refuses_weights_that_need_gradients(layer) -> None:
    with pytest.raises(RuntimeError, match="inference"):
        pack(layer, "w", layer.weight)


def test_the_switch_turns_onednn_off(layer, monkeypatch) -> None:
    monkeypatch.setenv("DEDER_ONEDNN", "0")
    assert not packed_linear.onednn_enabled()
    with torch.no_grad():
        assert pack(layer, "w", layer.weight).onednn is None


def test_row_counts_run_in_few_buckets() -> None:
    """Few-row calls run exactly; above EXACT_ROWS a row count is padded by at most 1/8 into 8 buckets
    per octave, so the KG's varying text lengths build few oneDNN primitives."""
    exact = packed_linear.EXACT_ROWS
    assert [packed_linear.bucket_rows(m) for m in range(1, exact + 1)] == list(range(1, exact + 1))
    buckets = {packed_linear.bucket_rows(m) for m in range(exact + 1, 1025)}
    assert len(buckets) <= 8 * 6 + 1
    for m in range(1, 5000):
        assert m <= packed_linear.bucket_rows(m) <= m + m // 8


@pytest.mark.parametrize("rows", [17, 349, 1106])
def test_padded_row_counts_give_the_unpadded_values(layer, rows) -> None:
    x, residual = torch.randn(rows, 48), torch.randn(rows, 96)
    with torch.no_grad():
        w = pack(layer, "w", layer.weight, bias=layer.bias)
        out = linear(x.view(1, rows, 48), w)
        assert out.shape == (1, rows, 96) and out.is_contiguous()
        torch.testing.assert_close(out[0], F.linear(x, layer.weight, layer.bias), atol=1e-5, rtol=1e-5)
        fused = linear_add(residual, x, w)
        assert fused.shape == (rows, 96)
        torch.testing.assert_close(fused, residual + F.linear(x, layer.weight, layer.bias), atol=1e-5, rtol=1e-5)


def test_padded_calls_work_in_and_outside_inference_mode(layer) -> None:
    """The padding buffer is shared across calls: one made under inference_mode serves no_grad calls too."""
    x = torch.randn(40, 48)
    with torch.inference_mode():
        w = pack(layer, "w", layer.weight)
        first = linear(x, w)
    with torch.no_grad():
        second = linear(x[:30], pack(layer, "w2", layer.weight))
    torch.testing.assert_close(second, first[:30])
