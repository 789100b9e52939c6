"""The optimizer's state beside a training checkpoint: safetensors + JSON (no pickle), so a stopped Φ_R or
Φ_P loop resumes exactly where it stopped (deder_training.learning.distill). Training-only, so it lives here and not
in the robot-side packages."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch
from deder_pretrained.checkpoint import CheckpointError, load_tensors, read_json, save_tensors, write_json


def save_training_state(directory: Path, optimizer: torch.optim.Optimizer, step: int, extra: dict[str, Any]) -> None:
    """Optimizer state as safetensors + JSON (no pickle), so a run resumes exactly where it stopped."""
    directory.mkdir(parents=True, exist_ok=True)
    state = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, entry in state["state"].items():
        for key, value in entry.items():
            if torch.is_tensor(value):
                tensors[f"{idx}.{key}"] = value
            else:
                scalars.setdefault(str(idx), {})[key] = value
    save_tensors(directory / "optimizer_state.safetensors", tensors)
    write_json(
        directory / "training_state.json",
        {"step": step, "param_groups": state["param_groups"], "scalars": scalars, **extra},
    )


def load_training_state(directory: Path, optimizer: torch.optim.Optimizer) -> dict[str, Any]:
    """Restore the optimizer saved by save_training_state; returns the JSON part (step, extras)."""
    for name in ("optimizer_state.safetensors", "training_state.json"):
        if not (directory / name).is_file():
            raise CheckpointError(f"{directory}: missing {name}; cannot resume from this checkpoint")
    meta = read_json(directory / "training_state.json")
    state: dict[int, dict[str, Any]] = {}
    for name, tensor in load_tensors(directory / "optimizer_state.safetensors").items():
        idx, key = name.split(".", 1)
        state.setdefault(int(idx), {})[key] = tensor
    for idx, entry in meta.get("scalars", {}).items():
        state.setdefault(int(idx), {}).update(entry)
    try:
        optimizer.load_state_dict({"state": state, "param_groups": meta["param_groups"]})
    except (KeyError, ValueError) as exc:
        raise CheckpointError(f"{directory}: optimizer state does not fit this model ({exc})") from exc
    return meta
