"""Configuration of the planning-policy Φ_P: decoding settings (the GPT-2 shapes live in config.json)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any


@dataclass
class PlannerConfig:
    """Hyperparameters of Φ_P: rationale set -> plan string."""

    num_beams: int = 3
    """Beam width of plan decoding (paper: 3)."""
    max_new_tokens: int = 40
    """Decoding budget of a plan (paper: 40); plans end at EOS after 1–4 words."""
    max_input_tokens: int = 256
    """Prompt tokens kept (the rationale set); longer prompts keep their end, where the marker is."""
    max_plan_tokens: int = 16
    """Teacher-forcing cap of a plan's tokens during training."""
    avoid_futile_repeat: bool = True
    """No-progress guard (not in the paper): a_t is the best beam hypothesis outside the plans the KG
    stage reports futile (``EpisodeKG.futile``: a_{t-1} when it changed nothing, and every plan already
    issued in the same situation this episode), and not ``End`` unless Φ_R's next-action rationale is
    End. False: the paper's plain beam-search argmax."""

    inputs: str = "rationales"
    """What Φ_P reads: ``rationales`` (Φ_R's rationale set: DeDer) or ``observations`` (the task and the
    step's KG-stage text, no Φ_R: the End2End baseline of ``deder compare``; in-process only)."""

    def __post_init__(self) -> None:
        """Validate every field; errors name the field, the expectation and the value given."""
        if self.inputs not in ("rationales", "observations"):
            raise ValueError(f"PlannerConfig.inputs must be rationales|observations, got {self.inputs!r}")
        for name in ("num_beams", "max_new_tokens", "max_input_tokens", "max_plan_tokens"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"PlannerConfig.{name} must be a positive int, got {value!r}")
        if not isinstance(self.avoid_futile_repeat, bool):
            raise ValueError(f"PlannerConfig.avoid_futile_repeat must be a bool, got {self.avoid_futile_repeat!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form for policy_config.json."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlannerConfig:
        """Inverse of to_dict; unknown keys are an error so a config mismatch is not silently ignored."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"PlannerConfig: unknown fields {unknown}; known fields are {sorted(known)}")
        return cls(**data)
