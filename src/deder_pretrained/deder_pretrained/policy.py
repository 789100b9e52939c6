"""The base of Φ_R and Φ_P (in the manner of lerobot's ``PreTrainedPolicy``): a transformers backbone, a
domain tokenizer and the policy's own config, saved to and loaded from one self-validating checkpoint
directory (deder_pretrained.checkpoint).

A subclass names its ``kind``, the key its config is stored under in ``policy_config.json``
(``config_key``), its config and backbone classes, the files a checkpoint of it must hold beyond the
common ones, and how its tensors are grouped into safetensors files (``tensor_groups``); everything else
— the layout, the manifest, the checks and their error messages — is written once, here.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, ClassVar

import torch
from torch import nn
from transformers import PreTrainedTokenizerFast

from deder_pretrained import checkpoint as ckpt

#: Files every policy checkpoint holds (beside ``manifest.json``, written last).
COMMON_FILES: tuple[str, ...] = (
    "policy_config.json", "config.json", "model.safetensors", "tokenizer.json", "tokenizer_config.json",
    "training_config.json", "data_hashes.json",
)  # fmt: skip


class PretrainedPolicy(nn.Module):
    """A student policy that saves and loads itself as a checkpoint directory.

    Subclasses set the class attributes below and keep ``config``, ``backbone`` and ``tokenizer``
    attributes; ``from_pretrained`` builds one through ``from_parts``.
    """

    @contextmanager
    def evaluating(self) -> Iterator[None]:
        """Eval mode for a block, the previous mode restored after. Already in eval mode (serving) it
        walks no modules: ``eval()`` visits every submodule, which on the tiny models costs more than
        the planner's matmuls."""
        if not self.training:
            yield
            return
        self.eval()
        try:
            yield
        finally:
            self.train()

    kind: ClassVar[str]
    """The manifest's ``kind`` (``reasoning_policy`` / ``planning_policy``): a Φ_P directory given as Φ_R fails."""
    config_key: ClassVar[str]
    """Key of the policy's config in ``policy_config.json`` (``reasoner`` / ``planner``)."""
    config_class: ClassVar[type]
    """The policy's config dataclass, with ``to_dict`` / ``from_dict``."""
    backbone_class: ClassVar[type]
    """The transformers model class of the backbone (built from ``config.json``, weights from safetensors)."""
    extra_files: ClassVar[tuple[str, ...]] = ()
    """Files a checkpoint must hold beyond COMMON_FILES (say, Φ_R's ``prompt_pools.safetensors``)."""

    config: Any
    backbone: Any
    tokenizer: PreTrainedTokenizerFast

    @classmethod
    def required_files(cls) -> tuple[str, ...]:
        """Every file a checkpoint of this policy must hold and list in its manifest."""
        return (*COMMON_FILES, *cls.extra_files)

    def tensor_groups(self) -> dict[str, dict[str, torch.Tensor]]:
        """Safetensors file name -> the tensors it stores; by default every tensor (each shared storage once)
        in ``model.safetensors``."""
        return {"model.safetensors": ckpt.unique_state_dict(self)}

    def policy_meta(self) -> dict[str, Any]:
        """Fields of ``policy_config.json`` beside ``kind`` and the config (none by default)."""
        return {}

    @classmethod
    def from_parts(cls, config: Any, backbone: Any, tokenizer: PreTrainedTokenizerFast, meta: dict[str, Any]) -> PretrainedPolicy:
        """The policy from its loaded parts (``meta``: the whole ``policy_config.json``)."""
        return cls(config, backbone, tokenizer)

    def save_pretrained(
        self, directory: str | Path, training_config: dict[str, Any] | None = None,
        data_hashes: dict[str, str] | None = None,
    ) -> Path:  # fmt: skip
        """Write a self-validating checkpoint directory (safetensors + JSON, hashed in manifest.json)."""
        path = Path(directory)
        path.mkdir(parents=True, exist_ok=True)
        ckpt.write_json(path / "policy_config.json",
                        {"kind": self.kind, self.config_key: self.config.to_dict(), **self.policy_meta()})
        self.backbone.config.to_json_file(str(path / "config.json"))
        for name, tensors in self.tensor_groups().items():
            ckpt.save_tensors(path / name, tensors)
        self.tokenizer.save_pretrained(str(path))
        ckpt.write_json(path / "training_config.json", training_config or {})
        ckpt.write_json(path / "data_hashes.json", data_hashes or {})
        ckpt.write_manifest(path, self.kind)
        return path

    @classmethod
    def from_pretrained(cls, directory: str | Path) -> PretrainedPolicy:
        """Load a checkpoint written by save_pretrained, in eval mode.

        Raises:
            CheckpointError: a missing or corrupt file, a checkpoint of another kind, or a config that does
                not fit the stored tensors.
        """
        path = ckpt.verify_directory(directory, cls.kind, cls.required_files())
        meta = ckpt.read_json(path / "policy_config.json")
        try:
            config = cls.config_class.from_dict(meta[cls.config_key])
            backbone_config = cls.backbone_class.config_class.from_json_file(str(path / "config.json"))
            backbone = cls.backbone_class(backbone_config)
            tokenizer = PreTrainedTokenizerFast.from_pretrained(str(path))
            policy = cls.from_parts(config, backbone, tokenizer, meta)
        except (KeyError, ValueError, TypeError, OSError) as exc:
            raise ckpt.CheckpointError(f"{path}: config mismatch or invalid config ({exc})") from exc
        tensors: dict[str, torch.Tensor] = {}
        for name in ("model.safetensors", *(f for f in cls.extra_files if f.endswith(".safetensors"))):
            tensors.update(ckpt.load_tensors(path / name))
        ckpt.load_into(policy, tensors, path)
        backbone.tie_weights()
        return policy.eval()
