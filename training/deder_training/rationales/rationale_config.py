"""Settings of the rationale dataset construction (Algorithm 2), one dataclass with a docstring per field."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from deder_training.rationales.critic import CRITIC_KINDS

MODES = ("deder", "few-shot")
DECODINGS = ("teacher", "contrastive")


@dataclass
class RationaleConfig:
    """How D_exp becomes D_Rtn."""

    mode: str = "deder"
    """``deder``: retrieved examples + self-critic with retries; ``few-shot``: fixed examples, no critic."""
    k: int = 3
    """In-context examples per query (top-k of F; the first k seed examples in few-shot mode)."""
    max_retries: int = 3
    """Critic rejections retried with newly retrieved examples before the transition is rejected."""
    critic: str = "auto"
    """``rule``, ``llm``, ``rule+llm``, ``none`` or ``auto`` (rule for the oracle, llm for LLM teachers)."""
    critic_votes: int = 3
    """Phrasings of q_cri asked; the majority decides."""
    critic_teacher: dict[str, Any] | None = None
    """TeacherConfig of a separate critic LLM (None: the teacher criticises itself)."""
    encoder: str = "minilm"
    """Sentence encoder E of F: ``minilm`` (all-MiniLM-L6-v2) or ``lexical`` (tests, no model)."""
    retry_temperature: float = 0.7
    """Sampling temperature of retries (attempt 0 is greedy), so a retry is not a replay."""
    seed: int = 0
    """Seed of the retry sampling and of the example subsampling on retries."""
    wave: int = 1
    """Transitions annotated at once, all against D_Rtn as it was when their wave began (1: Algorithm 2
    exactly; more pays off with an openai teacher's concurrency)."""
    limit: int | None = None
    """Use only the first ``limit`` transitions of D_exp (None: all)."""
    max_consecutive_failures: int = 20
    """Circuit breaker: after this many transitions in a row end in a teacher error (its transport retries
    spent each time), the endpoint is taken to be unusable and the build stops with an error naming it;
    every reply already received stays in the call cache. 0 turns the breaker off."""
    samples: int = 1
    """Rationale sets drawn per transition, each its own D_Rtn row with its ``sample`` index (SCoTD: 3);
    more than 1 needs ``temperature`` > 0."""
    temperature: float = 0.0
    """Sampling temperature of every query's first attempt (0: greedy; SCoTD: 0.7), seeded by ``seed``
    and the sample index, so a rerun draws the same samples."""
    decoding: str = "teacher"
    """``teacher``: the teacher's own decoding; ``contrastive`` (SCOTT): each token by log p(t | prompt
    with the expert's plan) - contrast_weight * log p(t | prompt with a perturbed plan), greedily (a local
    teacher only: it needs the token log-probabilities)."""
    contrast_weight: float = 1.0
    """The perturbed prompt's weight in contrastive decoding (SCOTT's code calls it interpolation)."""
    counterfactual: bool = False
    """Also write, per transition, a ``counterfactual`` row: a perturbed plan (another plan of the
    episode) with the rationales the teacher writes for it. Φ_P learns that plan from those rationales
    (SCOTT's counterfactual objective: follow the rationale); Φ_R never trains on them."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.critic not in (*CRITIC_KINDS, "auto"):
            raise ValueError(f"critic must be one of {(*CRITIC_KINDS, 'auto')}, got {self.critic!r}")
        if self.k < 0 or self.max_retries < 0 or self.critic_votes < 1 or self.wave < 1:
            raise ValueError(
                "need k >= 0, max_retries >= 0, critic_votes >= 1, wave >= 1; got "
                f"{self.k}, {self.max_retries}, {self.critic_votes}, {self.wave}"
            )
        if self.max_consecutive_failures < 0:
            raise ValueError(f"max_consecutive_failures must be >= 0, got {self.max_consecutive_failures}")
        if self.limit is not None and self.limit < 0:
            raise ValueError(f"limit must be >= 0 or None, got {self.limit}")
        if self.retry_temperature < 0 or self.temperature < 0:
            raise ValueError(
                f"retry_temperature and temperature must be >= 0, got {self.retry_temperature}, {self.temperature}"
            )
        if self.samples < 1:
            raise ValueError(f"samples must be >= 1, got {self.samples}")
        if self.samples > 1 and self.temperature == 0:
            raise ValueError(f"samples={self.samples} needs temperature > 0 (greedy samples are all the same)")
        if self.decoding not in DECODINGS:
            raise ValueError(f"decoding must be one of {DECODINGS}, got {self.decoding!r}")
        if self.decoding == "contrastive" and self.samples > 1:
            raise ValueError("decoding 'contrastive' is greedy: it takes samples=1")

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> RationaleConfig:
        """Build from a mapping; unknown keys are an error naming the valid ones."""
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown rationale config keys {unknown}; valid keys are {sorted(known)}")
        return cls(**data)

    def critic_for(self, teacher_kind: str) -> str:
        """The critic kind actually used: few-shot has none; ``auto`` depends on the teacher."""
        if self.mode == "few-shot":
            return "none"
        if self.critic != "auto":
            return self.critic
        return "rule" if teacher_kind == "oracle" and not self.critic_teacher else "llm"

    def changed(self) -> dict[str, Any]:
        """The fields set away from their defaults (the rationales stage's fingerprint adds these, so the
        default construction keeps the fingerprint it had before the fields existed)."""
        default = RationaleConfig()
        return {
            f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) != getattr(default, f.name)
        }

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready copy (a critic teacher's key is masked)."""
        out = asdict(self)
        if out["critic_teacher"] and out["critic_teacher"].get("api_key"):
            out["critic_teacher"] = {**out["critic_teacher"], "api_key": "<set>"}
        return out
