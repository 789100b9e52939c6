"""Checkpoint directories for Φ_R and Φ_P: safetensors + JSON only, every file hashed in a manifest.

Layout (one ``PretrainedPolicy.save_pretrained`` directory, deder_pretrained.policy)::

    policy_config.json       the policy's own config (kind, sizes, prompt length, Ψ variant, ...)
    config.json              the transformers backbone config (T5Config / GPT2Config)
    model.safetensors        backbone (+ Ψ) weights
    prompt_pools.safetensors θ_Pre, θ_Pos, θ_Dec (Φ_R only)
    tokenizer.json, tokenizer_config.json, special_tokens_map.json
    training_config.json     how it was trained ({} when built untrained)
    data_hashes.json         sha256 of the data it was trained on ({} when built untrained)
    manifest.json            sha256 of every file above, so corruption is caught before loading

Nothing is ever unpickled: tensors come from safetensors, everything else from JSON.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
from deder_msgs_py.hashing import sha256_file
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

MANIFEST = "manifest.json"
FORMAT_VERSION = 1


class CheckpointError(RuntimeError):
    """A checkpoint directory that is missing a file, corrupt, or does not match its config."""


def write_json(path: Path, obj: Any) -> None:
    """Write JSON with sorted keys so identical content gives identical hashes."""
    path.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")


def save_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    """Save tensors as safetensors (contiguous, detached CPU copies; tied weights are stored once each)."""
    save_file({k: v.detach().cpu().contiguous().clone() for k, v in tensors.items()}, str(path))


def is_temporary(name: str) -> bool:
    """A writer's scratch file (``.tmp*``, ``*.tmp``) that a killed save can leave behind."""
    return name.startswith(".tmp") or name.endswith(".tmp") or ".tmp." in name


def write_manifest(directory: Path, kind: str) -> None:
    """Record the sha256 of every file in ``directory`` (written last, after all other files); scratch
    files a killed earlier save left there are removed, never listed."""
    for p in directory.iterdir():
        if p.is_file() and is_temporary(p.name):
            p.unlink()
    files = {
        p.name: sha256_file(p) for p in sorted(directory.iterdir()) if p.is_file() and p.name != MANIFEST
    }
    write_json(directory / MANIFEST, {"format_version": FORMAT_VERSION, "kind": kind, "files": files})


def verify_directory(directory: str | Path, kind: str, required: tuple[str, ...]) -> Path:
    """Check that ``directory`` is a complete, uncorrupted checkpoint of ``kind``.

    Raises:
        CheckpointError: naming the missing file, the hash mismatch, or the wrong kind.
    """
    path = Path(directory)
    if not path.is_dir():
        raise CheckpointError(f"checkpoint directory {str(path)!r} does not exist or is not a directory")
    manifest_path = path / MANIFEST
    if not manifest_path.is_file():
        raise CheckpointError(f"{path}: missing {MANIFEST}; not a save_pretrained directory of a {kind}")
    try:
        manifest = json.loads(manifest_path.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{manifest_path}: corrupt JSON ({exc})") from exc
    if manifest.get("kind") != kind:
        raise CheckpointError(f"{path}: holds a {manifest.get('kind')!r} checkpoint, expected {kind!r}")
    files = manifest.get("files", {})
    for name in required:
        if not (path / name).is_file():
            raise CheckpointError(f"{path}: missing required file {name!r}")
        if name not in files:
            raise CheckpointError(f"{path}: {name!r} is not listed in {MANIFEST}")
    for name, expected in files.items():
        if not (path / name).is_file():
            raise CheckpointError(f"{path}: missing file {name!r} listed in {MANIFEST}")
        if sha256_file(path / name) != expected:
            raise CheckpointError(f"{path}: {name!r} is corrupt (sha256 does not match {MANIFEST})")
    return path


def read_json(path: Path) -> Any:
    """Read a JSON file, turning a parse failure into a CheckpointError."""
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"{path}: corrupt JSON ({exc})") from exc


def load_tensors(path: Path) -> dict[str, torch.Tensor]:
    """Load a safetensors file, turning a parse failure into a CheckpointError."""
    try:
        return load_file(str(path))
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"{path}: corrupt safetensors file ({exc})") from exc


def load_into(module: torch.nn.Module, tensors: dict[str, torch.Tensor], source: Path) -> None:
    """Load ``tensors`` into ``module`` strictly, reporting missing/unexpected keys and shape mismatches.

    Tied parameters (e.g. lm_head tied to the embedding) may be absent from the file; they are filled
    by the tie, so only keys that are not aliases of a stored tensor count as missing.
    """
    own = module.state_dict()
    for name, tensor in tensors.items():
        if name in own and own[name].shape != tensor.shape:
            raise CheckpointError(
                f"{source}: tensor {name!r} has shape {tuple(tensor.shape)}, the config expects "
                f"{tuple(own[name].shape)} (config mismatch)"
            )
    unexpected = sorted(set(tensors) - set(own))
    if unexpected:
        raise CheckpointError(f"{source}: unexpected tensors {unexpected[:5]} (config mismatch)")
    stored_ptrs = {own[k].data_ptr() for k in tensors if k in own}
    missing = sorted(k for k in set(own) - set(tensors) if own[k].data_ptr() not in stored_ptrs)
    if missing:
        raise CheckpointError(f"{source}: missing tensors {missing[:5]} (config mismatch)")
    module.load_state_dict(tensors, strict=False)


def unique_state_dict(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    """State dict with each shared storage stored once (safetensors refuses aliased tensors)."""
    seen: set[int] = set()
    out: dict[str, torch.Tensor] = {}
    for name, tensor in module.state_dict().items():
        if tensor.data_ptr() in seen:
            continue
        seen.add(tensor.data_ptr())
        out[name] = tensor
    return out
