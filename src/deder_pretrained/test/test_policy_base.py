"""PretrainedPolicy: one checkpoint layout for every student (a toy subclass here; Φ_R and Φ_P have their own
tests in their packages), its manifest, its refusals."""

from dataclasses import asdict, dataclass

import pytest
import torch
from deder_pretrained.checkpoint import MANIFEST, CheckpointError, read_json
from deder_pretrained.likelihood import IGNORE_INDEX, sequence_log_likelihood
from deder_pretrained.policy import COMMON_FILES, PretrainedPolicy
from transformers import GPT2Config, GPT2LMHeadModel

from deder_training.learning.tokenization import train_domain_tokenizer


@dataclass
class ToyConfig:
    width: int = 3

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "ToyConfig":
        return cls(**data)


class ToyPolicy(PretrainedPolicy):
    kind = "toy_policy"
    config_key = "toy"
    config_class = ToyConfig
    backbone_class = GPT2LMHeadModel
    extra_files = ("head.safetensors",)

    def __init__(self, config: ToyConfig, backbone: GPT2LMHeadModel, tokenizer) -> None:
        super().__init__()
        self.config, self.backbone, self.tokenizer = config, backbone, tokenizer
        self.head = torch.nn.Parameter(torch.randn(config.width))

    def tensor_groups(self) -> dict:
        groups = super().tensor_groups()
        groups["model.safetensors"].pop("head")
        return {**groups, "head.safetensors": {"head": self.head}}

    def policy_meta(self) -> dict:
        return {"note": "toy"}


def _toy(seed: int = 0) -> ToyPolicy:
    torch.manual_seed(seed)
    tokenizer = train_domain_tokenizer(["pick up the apple", "put it in the fridge"])
    backbone = GPT2LMHeadModel(GPT2Config(vocab_size=len(tokenizer), n_positions=32, n_embd=16, n_layer=1, n_head=2))
    return ToyPolicy(ToyConfig(width=5), backbone, tokenizer)


def test_a_subclass_saves_its_groups_and_meta_and_loads_back_equal(tmp_path) -> None:
    policy = _toy()
    path = policy.save_pretrained(tmp_path / "toy", {"steps": 3}, {"rows": "abc"})
    manifest = read_json(path / MANIFEST)
    assert manifest["kind"] == "toy_policy" and set(COMMON_FILES) | {"head.safetensors"} <= set(manifest["files"])
    meta = read_json(path / "policy_config.json")
    assert meta == {"kind": "toy_policy", "toy": {"width": 5}, "note": "toy"}
    assert read_json(path / "training_config.json") == {"steps": 3}
    back = ToyPolicy.from_pretrained(path)
    assert not back.training and back.config == policy.config
    for (name, a), (_, b) in zip(policy.state_dict().items(), back.state_dict().items(), strict=True):
        assert torch.equal(a, b), name
    assert back.backbone.lm_head.weight.data_ptr() == back.backbone.transformer.wte.weight.data_ptr()  # tied again


def test_refusals_name_the_problem(tmp_path) -> None:
    path = _toy().save_pretrained(tmp_path / "toy")
    with pytest.raises(CheckpointError, match="expected 'other_policy'"):
        type("Other", (ToyPolicy,), {"kind": "other_policy"}).from_pretrained(path)
    (path / "head.safetensors").write_bytes(b"not tensors")
    with pytest.raises(CheckpointError, match="'head.safetensors' is corrupt"):
        ToyPolicy.from_pretrained(path)
    path = _toy().save_pretrained(tmp_path / "toy2")
    (path / "head.safetensors").unlink()
    with pytest.raises(CheckpointError, match="missing required file 'head.safetensors'"):
        ToyPolicy.from_pretrained(path)
    path = _toy().save_pretrained(tmp_path / "toy3")
    meta = read_json(path / "policy_config.json")
    (path / "policy_config.json").write_text('{"kind": "toy_policy", "toy": {"depth": 2}}')
    assert meta["toy"] == {"width": 5}
    with pytest.raises(CheckpointError, match="corrupt|config mismatch"):  # the manifest catches the edit first
        ToyPolicy.from_pretrained(path)


def test_sequence_log_likelihood_ignores_the_ignored_positions() -> None:
    logits = torch.log(torch.tensor([[[0.5, 0.5], [0.9, 0.1], [0.2, 0.8]]]))
    labels = torch.tensor([[0, IGNORE_INDEX, 1]])
    assert torch.allclose(sequence_log_likelihood(logits, labels), torch.log(torch.tensor([0.5 * 0.8])))
