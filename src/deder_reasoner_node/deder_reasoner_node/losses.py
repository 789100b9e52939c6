"""Losses of Φ_R (paper §4.2): rationale likelihood L_Rtn and the behaviour-based triplet loss L_Con (the
per-rationale log-likelihoods come from deder_pretrained.likelihood)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F


def rationale_loss(log_likelihood: torch.Tensor, weights: Sequence[float] | None = None) -> torch.Tensor:
    """L_Rtn = -E[Σ_i w_i log Φ_R(r_i | g)] from per-rationale log-likelihoods (B, m); ``weights`` None is
    the paper's unweighted sum (every w_i = 1)."""
    if log_likelihood.dim() != 2:
        raise ValueError(f"rationale_loss expects (batch, m) log-likelihoods, got shape {tuple(log_likelihood.shape)}")
    if weights is None:
        return -log_likelihood.sum(dim=1).mean()
    if len(weights) != log_likelihood.shape[1]:
        raise ValueError(f"rationale_loss: {len(weights)} weights for {log_likelihood.shape[1]} rationales")
    w = torch.tensor(list(weights), dtype=log_likelihood.dtype, device=log_likelihood.device)
    return -(log_likelihood * w).sum(dim=1).mean()


def slot_embeddings(z_hat: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean-pool ẑ over valid tokens per rationale slot: (B, m, T, d), (B, m, T) -> (B, m, d)."""
    weights = mask.to(z_hat.dtype).unsqueeze(-1)
    return (z_hat * weights).sum(2) / weights.sum(2).clamp(min=1.0)


def slot_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """d(ẑ, ẑ') = Σ_i ||e_i - e'_i||: the sum over rationale slots of the L2 distance, (B, m, d) -> (B,)."""
    return (a - b).pow(2).sum(-1).add(1e-8).sqrt().sum(-1)


def contrastive_loss(
    anchor: torch.Tensor, positive: torch.Tensor, negative: torch.Tensor, margin: float
) -> torch.Tensor:
    """L_Con = E[max(0, d(ẑ, ẑ+) - d(ẑ, ẑ-) + ε)] over (B, m, d) slot embeddings; 0 for an empty batch."""
    if anchor.shape[0] == 0:
        return anchor.sum() * 0.0
    return F.relu(slot_distance(anchor, positive) - slot_distance(anchor, negative) + margin).mean()
