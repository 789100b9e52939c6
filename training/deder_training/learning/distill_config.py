"""The settings of both distillation loops, :class:`DistillConfig`: plain data, importable without torch
(the command line builds its defaults for ``--help`` from it; ``learning.distill`` runs the loops)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from deder_planner_node.configuration_planner import PlannerConfig
from deder_reasoner_node.configuration_reasoner import ReasonerConfig

LR_SCHEDULES = ("constant", "cosine")


#: DistillConfig fields that change no trained weight (same run, same result): not in a stage's fingerprint.
RESULT_NEUTRAL = ("output_dir", "progress", "save_every", "log_every", "grad_accum", "device")
#: Fields only the Φ_P loop reads: changing them never redoes Φ_R.
PLANNER_ONLY = ("planner_steps", "planner_batch_size", "planner_rationales", "pretrained_gpt2", "planner")


@dataclass
class DistillConfig:
    """Settings of both distillation loops (one CLI layer parses this)."""

    size: str = "tiny"
    """Model size preset (deder_training.learning.model_sizes.SIZES)."""
    seed: int = 0
    """Seed of initialisation and of batch sampling."""
    reasoner_steps: int = 300
    """Optimizer steps of the reasoning-policy loop."""
    planner_steps: int = 300
    """Optimizer steps of the planning-policy loop."""
    batch_size: int = 8
    """Φ_R anchors per step (each also brings a positive and a negative KG for L_Con)."""
    planner_batch_size: int = 32
    """Φ_P rows per step (a Φ_P step is ~30x cheaper than a Φ_R step)."""
    lr: float = 1e-3
    """Peak AdamW learning rate of both loops."""
    lr_schedule: str = "constant"
    """constant, or cosine (decay to 0 over the loop's steps); both after a linear warm-up."""
    warmup_fraction: float = 0.05
    """Share of each loop's steps spent warming the learning rate up linearly from ~0."""
    grad_clip: float = 1.0
    """Gradient-norm clip."""
    save_every: int = 100
    """Checkpoint every this many steps (and at the end)."""
    log_every: int = 10
    """Record losses in metrics.json every this many steps."""
    output_dir: str | None = None
    """Root of checkpoints/metrics; None trains in memory without checkpoints (tests)."""
    planner_rationales: str = "generated"
    """generated: Φ_P learns from Φ_R's own rationales (Algorithm 1); teacher: from D_Rtn's (ablation)."""
    copy_pretrain_steps: int = 0
    """Steps of copy pretraining (deder_training.learning.pretrain) of a randomly initialised T5 backbone on the
    records' input texts before the Φ_R loop; skipped when pretrained weights were loaded."""
    pretrained_t5: str | None = None
    """Local directory of pretrained T5 weights (else the HF cache for `paper`, else random)."""
    pretrained_gpt2: str | None = None
    """Local directory of pretrained GPT-2 weights (else the HF cache for `paper`, else random)."""
    progress: bool = True
    """Show tqdm bars."""
    device: str = "cpu"
    """torch device of both loops (``cuda``, ``cuda:1``, ...); checkpoints are written the same either way
    and the trained policies come back on the CPU, where the nodes and evaluation run them."""
    grad_accum: int = 1
    """Parts each worker cuts its share of the global batch into, one backward each (gradient
    accumulation: less memory per pass, the same update). The global batch stays ``batch_size``."""
    mixed_precision: str = "no"
    """no, bf16 (GPU or CPU) or fp16 (GPU, with loss scaling): torch autocast of the forward passes."""
    reasoner: ReasonerConfig = field(default_factory=ReasonerConfig)
    """Φ_R hyperparameters (prompt length, Ψ variant, mode, margin, ...)."""
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """Φ_P hyperparameters (beams, decoding budget, ...)."""

    def __post_init__(self) -> None:
        """Validate; errors name the field, the expectation and the value given."""
        for name in ("batch_size", "planner_batch_size", "save_every", "log_every", "grad_accum"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"DistillConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        for name in ("reasoner_steps", "planner_steps", "copy_pretrain_steps"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"DistillConfig.{name} must be >= 0, got {getattr(self, name)!r}")
        if self.planner_rationales not in ("generated", "teacher"):
            raise ValueError(f"DistillConfig.planner_rationales must be generated|teacher, got {self.planner_rationales!r}")
        if not self.lr > 0:
            raise ValueError(f"DistillConfig.lr must be > 0, got {self.lr!r}")
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"DistillConfig.lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        check_device(self.device)
        check_precision(self.mixed_precision, self.device)
        if not 0.0 <= float(self.warmup_fraction) < 1.0:
            raise ValueError(f"DistillConfig.warmup_fraction must be in [0, 1), got {self.warmup_fraction!r}")

    def fingerprint(self, phase: str) -> dict[str, Any]:
        """What makes the ``phase`` loop's result (``reasoner`` / ``planner``): every field, the nested
        ReasonerConfig and PlannerConfig included, except those that change no weights (where files go,
        logging, checkpoint spacing, gradient-accumulation parts, the device) and, for Φ_R, Φ_P's own
        fields. A field added later is part of it by default, so a cached stage never hides it."""
        if phase not in ("reasoner", "planner"):
            raise ValueError(f"DistillConfig.fingerprint: phase must be reasoner or planner, got {phase!r}")
        data = asdict(self)
        for name in RESULT_NEUTRAL:
            data.pop(name)
        if phase == "reasoner":
            for name in PLANNER_ONLY:
                data.pop(name)
        return data

    def lr_at(self, step: int, steps: int) -> float:
        """Learning rate of optimizer step ``step`` (0-based) of a ``steps``-step loop; a pure function of
        the step, so a resumed loop continues the schedule exactly."""
        warmup = max(1, round(self.warmup_fraction * steps))
        scale = min(1.0, (step + 1) / warmup)
        if self.lr_schedule == "cosine":
            scale *= 0.5 * (1.0 + math.cos(math.pi * min(step, steps) / max(1, steps)))
        return self.lr * scale




#: torch autocast settings of ``DistillConfig.mixed_precision``.
PRECISIONS = ("no", "bf16", "fp16")


def check_device(name: str) -> None:
    """A clear error for a device that is not ``cpu`` or an available ``cuda[:N]`` (torch is imported only
    for a device other than the plain CPU)."""
    if name != "cpu":
        from deder_training.learning.workers import resolve_device

        resolve_device(name)


def check_precision(precision: str, device: str) -> None:
    """A clear error for an unknown precision or fp16 without a GPU."""
    if precision not in PRECISIONS:
        raise ValueError(f"mixed precision must be one of {PRECISIONS}, got {precision!r}")
    if precision == "fp16" and not str(device).startswith("cuda"):
        raise ValueError("mixed precision fp16 needs a CUDA device (--device cuda); on a CPU use bf16 or no")
