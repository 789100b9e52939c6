"""The sequence log-likelihood both students are trained by: L_Rtn sums it over Φ_R's m rationales,
L_Plan is its negative on Φ_P's plan tokens (paper §4.2)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

IGNORE_INDEX = -100
"""Label of a position that takes no part in a likelihood (prompt tokens, padding)."""


def sequence_log_likelihood(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Sum of token log-probabilities per row: logits (N, L, V), labels (N, L) with -100 ignored -> (N,)."""
    logp = F.log_softmax(logits.float(), dim=-1)
    valid = labels != IGNORE_INDEX
    picked = logp.gather(-1, labels.clamp(min=0).unsqueeze(-1)).squeeze(-1)  # (N, L)
    return (picked * valid).sum(-1)
