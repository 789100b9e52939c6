"""The checkpoints of the distillation loops (``deder_training.learning.distill``), following lerobot:
``<out>/<reasoner|planner>/checkpoints/<step>/{pretrained_model, training_state}`` plus a ``last`` link and
``metrics.json``; resuming reads the newest intact one and refuses if the data changed.
"""

from __future__ import annotations

import logging
from dataclasses import asdict
from pathlib import Path
from typing import Any

from deder_pretrained import checkpoint as ckpt
from deder_training.learning import training_state
from deder_training.learning.distill_config import DistillConfig

log = logging.getLogger(__name__)


def distill_run_dir(config: DistillConfig, name: str) -> Path | None:
    """``<output_dir>/<name>`` (``reasoner``, ``planner``), or None when the loops save nothing."""
    return None if config.output_dir is None else Path(config.output_dir) / name


def save_checkpoint(run_dir: Path | None, policy, optimizer, step: int, config: DistillConfig, data: dict, metrics: list) -> None:
    """checkpoints/<step>/{pretrained_model, training_state} + last link + metrics.json."""
    if run_dir is None:
        return
    step_dir = run_dir / "checkpoints" / f"{step:06d}"
    policy.save_pretrained(step_dir / "pretrained_model", config_json(config), data)
    training_state.save_training_state(step_dir / "training_state", optimizer, step, {"metrics": metrics})
    last = run_dir / "checkpoints" / "last"
    tmp = last.with_name("last.tmp")
    tmp.unlink(missing_ok=True)
    tmp.symlink_to(step_dir.name)
    tmp.replace(last)  # atomic: a crash never leaves a dangling `last`
    ckpt.write_json(run_dir / "metrics.json", metrics)


def config_json(config: DistillConfig) -> dict[str, Any]:
    """The settings a checkpoint records."""
    return asdict(config)


def resume_checkpoint(run_dir: Path | None, loader, data: dict) -> tuple[Any, int, list, Path | None]:
    """(policy, step, metrics, training_state dir) from the newest intact checkpoint, or (None, 0, [], None).

    ``last`` first; when it is corrupt (a hash mismatch, a truncated file), the newest older step that
    loads is used instead, with a warning naming both, so one damaged save never blocks every rerun.
    """
    if run_dir is None or not (run_dir / "checkpoints").is_dir():
        return None, 0, [], None
    root = run_dir / "checkpoints"
    last = root / "last"
    newest_first = sorted((d.resolve() for d in root.iterdir() if d.is_dir() and d.name.isdigit()),
                          key=lambda d: int(d.name), reverse=True)
    candidates = list(dict.fromkeys(([last.resolve()] if last.exists() else []) + newest_first))
    if not candidates:
        return None, 0, [], None
    failures = []
    for step_dir in candidates:
        try:
            policy = loader(step_dir / "pretrained_model")
            meta = ckpt.read_json(step_dir / "training_state" / "training_state.json")
            step = int(meta["step"])
            ckpt.load_tensors(step_dir / "training_state" / "optimizer_state.safetensors")  # readable too
        except (ckpt.CheckpointError, OSError, KeyError, TypeError, ValueError) as err:
            failures.append(f"{step_dir.name}: {err}")
            log.warning("checkpoint %s cannot be resumed from (%s); trying an older one", step_dir, err)
            continue
        stored = ckpt.read_json(step_dir / "pretrained_model" / "data_hashes.json")
        if stored != data:
            raise ckpt.CheckpointError(f"{step_dir}: trained on other data {stored}, now given {data}; use a new output_dir")
        if failures:
            log.warning("resuming from checkpoint %s: the newer ones are corrupt (%s)", step_dir.name, "; ".join(failures))
        return policy, step, list(meta.get("metrics", [])), step_dir / "training_state"
    raise ckpt.CheckpointError(f"{root}: no checkpoint can be resumed from ({'; '.join(failures)}); "
                               "delete the folder to train from the start")
