"""Configuration of the reasoning-policy Φ_R: prompt pools, the attention module Ψ, decoding limits."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from deder_msgs_py.prompts import M_RATIONALES

# Ψ variants (paper Table 5): the full module and its ablations are switches of one implementation.
PSI_VARIANTS: tuple[str, ...] = ("causal_gated", "causal", "gated", "none", "plain")
# single_step: m slots in one batch, Ψ across slots, one batched decode. iterative: m sequential calls,
# each conditioned on the earlier rationales as text, no Ψ (the paper's "Iterative").
MODES: tuple[str, ...] = ("single_step", "iterative")


@dataclass
class ReasonerConfig:
    """Hyperparameters of Φ_R = Φ_Dec ∘ Ψ ∘ Φ_Enc (the T5 backbone's own shapes live in its config.json)."""

    m: int = M_RATIONALES
    """Number of rationales (and of prompt-pool slots); one per RL-specific query."""
    prompt_length: int = 20
    """Length of each prefix θ_Pre(i), postfix θ_Pos(i) and decoder θ_Dec(i) prompt (paper: 20)."""
    alpha: float = 0.5
    """Scale α of Ψ's output in ẑ = z + α(Ψ_c(z) + Ψ_g(z)) (paper: 0.5)."""
    psi: str = "causal_gated"
    """Ψ variant: causal_gated (DeDer), causal (−Ψ_g), gated (−Ψ_c), none (−both), plain (Ψ_a)."""
    psi_heads: int = 4
    """Attention heads of Ψ_c, Ψ_g and Ψ_a (one layer each)."""
    shared_graph: bool = True
    """Single-step: encode the graph text once per step, the slots' prompts attending to it one way
    (packed_encoder); False gives each slot its own bidirectional copy [θ_Pre(i); x; θ_Pos(i)]."""
    mode: str = "single_step"
    """single_step (all m rationales from one batched decode) or iterative (m sequential calls)."""
    max_input_tokens: int = 192
    """Encoder text tokens kept per slot (task + subgraph, plus earlier rationales when iterative)."""
    max_new_tokens: int = 16
    """Greedy decoding budget per rationale; teacher rationales are short phrases."""
    max_target_tokens: int = 24
    """Teacher-forcing length cap of a rationale during training (longer ones are truncated)."""
    contrastive_margin: float = 1.0
    """Margin ε of the triplet loss L_Con."""
    contrastive_weight: float = 0.1
    """Weight of L_Con against L_Rtn in the reasoning-policy objective."""
    ground_task: bool = False
    """Follow the task in Φ_R's input by the KG types its words name (``deder_task.grounding``; not in
    the paper). False for checkpoints written before the switch existed."""
    rationale_weights: tuple[float, ...] | None = None
    """Per-rationale weights w_i of L_Rtn in QUERIES order (None: the paper's unweighted sum). Not in the
    paper: a way to spend a small budget on the rationales the plan depends on."""

    def __post_init__(self) -> None:
        """Validate every field; errors name the field, the expectation and the value given."""
        for name in ("m", "prompt_length", "psi_heads", "max_input_tokens", "max_new_tokens", "max_target_tokens"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ReasonerConfig.{name} must be a positive int, got {value!r}")
        if self.psi not in PSI_VARIANTS:
            raise ValueError(f"ReasonerConfig.psi must be one of {PSI_VARIANTS}, got {self.psi!r}")
        if self.mode not in MODES:
            raise ValueError(f"ReasonerConfig.mode must be one of {MODES}, got {self.mode!r}")
        for name in ("shared_graph", "ground_task"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"ReasonerConfig.{name} must be a bool, got {getattr(self, name)!r}")
        if not 0.0 <= float(self.alpha) <= 10.0:
            raise ValueError(f"ReasonerConfig.alpha must be in [0, 10], got {self.alpha!r}")
        if float(self.contrastive_margin) < 0.0:
            raise ValueError(f"ReasonerConfig.contrastive_margin must be >= 0, got {self.contrastive_margin!r}")
        if self.rationale_weights is not None:
            weights = self.rationale_weights
            if (not isinstance(weights, (list, tuple)) or len(weights) != self.m
                    or not all(isinstance(w, (int, float)) and not isinstance(w, bool) and w >= 0 for w in weights)):
                raise ValueError(f"ReasonerConfig.rationale_weights must be None or {self.m} numbers >= 0, got {weights!r}")
            self.rationale_weights = tuple(float(w) for w in weights)
        if float(self.contrastive_weight) < 0.0:
            raise ValueError(f"ReasonerConfig.contrastive_weight must be >= 0, got {self.contrastive_weight!r}")

    @property
    def uses_psi(self) -> bool:
        """Ψ runs only in single-step mode and when not ablated away entirely."""
        return self.mode == "single_step" and self.psi != "none"

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form for policy_config.json."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ReasonerConfig:
        """Inverse of to_dict; unknown keys are an error so a config mismatch is not silently ignored."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"ReasonerConfig: unknown fields {unknown}; known fields are {sorted(known)}")
        return cls(**data)
