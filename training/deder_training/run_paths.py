"""Where a pipeline run's stages write, under its output root (deder_training.pipeline)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class RunPaths:
    """Where a run's stages write, under its output root."""

    root: Path

    def stage(self, name: str) -> Path:
        """The folder of a data stage: expert, categories, rationales, kg or eval."""
        return self.root / name

    @property
    def expert_jsonl(self) -> Path:
        return self.root / "expert" / "expert.jsonl"

    @property
    def expert_tasks(self) -> Path:
        return self.root / "expert" / "tasks.jsonl"

    @property
    def rationales_jsonl(self) -> Path:
        return self.root / "rationales" / "rationales.jsonl"

    @property
    def records_jsonl(self) -> Path:
        """D_Rtn with every row's subgraph: what the students train on."""
        return self.root / "kg" / "records.jsonl"

    @property
    def reader_dir(self) -> Path:
        """The goal reader a run trains (data.tasks alfred:DIR; deder goals train)."""
        return self.root / "goal_reader" / "reader"

    def seed_dir(self, seed: int) -> Path:
        return self.root / f"seed{seed}"
