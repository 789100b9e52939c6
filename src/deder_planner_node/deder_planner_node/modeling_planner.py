"""Planning-policy Φ_P on GPT-2 (paper §4.2): rationale set R -> plan string a, trained with L_Plan."""

from __future__ import annotations

from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any

import torch
from deder_msgs_py.prompts import NEXT_ACTION_SLOT, planner_input
from deder_reasoner_node.losses import IGNORE_INDEX, sequence_log_likelihood
from torch import nn
from transformers import GPT2Config, GPT2LMHeadModel, PreTrainedTokenizerFast

from deder_planner_node.beam_search import ranked_beam_search
from deder_planner_node.configuration_planner import PlannerConfig
from deder_planner_node.plan_grammar import build_trie, plan_token_ids
from deder_reasoner_node import checkpoint as ckpt

KIND = "planning_policy"
REQUIRED_FILES = (
    "policy_config.json", "config.json", "model.safetensors", "tokenizer.json",
    "tokenizer_config.json", "training_config.json", "data_hashes.json",
)  # fmt: skip


#: The widest search the no-progress guard tries before it gives up and returns the unguarded best.
GUARD_MAX_BEAMS = 64


def _reasoned_end(rationales: Sequence[str]) -> bool:
    """Whether Φ_R's next-action rationale says ``End`` (true when the set has no such slot)."""
    if len(rationales) <= NEXT_ACTION_SLOT:
        return True
    words = rationales[NEXT_ACTION_SLOT].split()
    return bool(words) and words[0].lower() == "end"


class PlanningPolicy(nn.Module):
    """Φ_P: the rationale set of a step -> one Table A.6 plan string."""

    def __init__(self, config: PlannerConfig, backbone: GPT2LMHeadModel, tokenizer: PreTrainedTokenizerFast) -> None:
        super().__init__()
        if tokenizer.eos_token_id is None:
            raise ValueError("PlanningPolicy: the tokenizer needs an eos token")
        if len(tokenizer) > backbone.config.vocab_size:
            raise ValueError(
                f"PlanningPolicy: tokenizer has {len(tokenizer)} tokens, backbone vocab_size is "
                f"{backbone.config.vocab_size}"
            )
        if config.max_input_tokens + config.max_new_tokens > backbone.config.n_positions:
            raise ValueError(
                f"PlanningPolicy: max_input_tokens + max_new_tokens = "
                f"{config.max_input_tokens + config.max_new_tokens} exceeds n_positions {backbone.config.n_positions}"
            )
        self.config, self.backbone, self.tokenizer = config, backbone, tokenizer

    def prompt_ids(self, rationales: Sequence[str]) -> list[int]:
        """Tokens of planner_input(R) up to its marker, keeping the end when too long."""
        ids = self.tokenizer(planner_input(rationales).rstrip(), add_special_tokens=False)["input_ids"]
        return ids[-self.config.max_input_tokens :]

    def plan_log_likelihood(self, rationale_sets: Sequence[Sequence[str]], plans: Sequence[str]) -> torch.Tensor:
        """log Φ_P(a | R) per example, teacher-forced, EOS included -> (B,)."""
        eos = self.tokenizer.eos_token_id
        pad = self.tokenizer.pad_token_id if self.tokenizer.pad_token_id is not None else eos
        rows, labels = [], []
        for rationales, plan in zip(rationale_sets, plans, strict=True):
            prompt = self.prompt_ids(rationales)
            target = plan_token_ids(self.tokenizer, plan)[: self.config.max_plan_tokens] + [eos]
            rows.append(prompt + target)
            labels.append([IGNORE_INDEX] * len(prompt) + target)
        longest = max(len(r) for r in rows)
        device = self.backbone.device
        ids = torch.full((len(rows), longest), pad, dtype=torch.long, device=device)
        lab = torch.full((len(rows), longest), IGNORE_INDEX, dtype=torch.long, device=device)
        attn = torch.zeros((len(rows), longest), dtype=torch.long, device=device)
        for i, (r, lb) in enumerate(zip(rows, labels, strict=True)):
            ids[i, : len(r)], lab[i, : len(lb)], attn[i, : len(r)] = torch.tensor(r), torch.tensor(lb), 1
        logits = self.backbone(input_ids=ids, attention_mask=attn).logits[:, :-1]  # predicts token t+1
        return sequence_log_likelihood(logits, lab[:, 1:])

    def plan_loss(self, rationale_sets: Sequence[Sequence[str]], plans: Sequence[str]) -> torch.Tensor:
        """L_Plan = -E[log Φ_P(a | R)]."""
        return -self.plan_log_likelihood(rationale_sets, plans).mean()

    @torch.no_grad()
    def generate(
        self, rationales: Sequence[str], allowed_objects: set[str] | None = None, avoid: Collection[str] = (),
    ) -> str:  # fmt: skip
        """Φ_P(R): beam search; with ``allowed_objects`` only grammatical plans over those names.

        With the config's no-progress guard on (``avoid_futile_repeat``), a hypothesis in ``avoid``
        (plans that made no progress, ``EpisodeKG.futile``), or ``End`` while Φ_R's next-action
        rationale is not (ending early gives up the task), is rejected inside the search: it takes no
        beam slot, so the answer is the best plan outside them, with a trie the next-best admissible
        one even when every first-ranked beam was banned (the search widens, up to GUARD_MAX_BEAMS
        beams, until one is found). Only if no plan at all is left does the unguarded best come back.
        """
        was_training = self.training
        self.eval()
        try:
            trie = build_trie(self.tokenizer, allowed_objects) if allowed_objects is not None else None
            search = lambda beams, reject=None: ranked_beam_search(  # noqa: E731
                self.backbone, self.prompt_ids(rationales), self.tokenizer.eos_token_id,
                beams, self.config.max_new_tokens, trie, reject,
            )  # fmt: skip
            decode = lambda ids: self.tokenizer.decode(ids, skip_special_tokens=True).strip()  # noqa: E731
            if self.config.avoid_futile_repeat:
                banned = {a.strip() for a in avoid}
                if not _reasoned_end(rationales):
                    banned.add("End")
                beams = self.config.num_beams
                while beams <= GUARD_MAX_BEAMS:  # wider until a plan outside the banned ones is found
                    ranked = search(beams, lambda ids: decode(ids) in banned)
                    if ranked:
                        return decode(ranked[0])
                    beams *= 4
            return decode(search(self.config.num_beams)[0])
        finally:
            self.train(was_training)

    def save_pretrained(
        self, directory: str | Path, training_config: dict[str, Any] | None = None,
        data_hashes: dict[str, str] | None = None,
    ) -> Path:  # fmt: skip
        """Write a self-validating checkpoint directory (safetensors + JSON, hashed in manifest.json)."""
        path = Path(directory)
        path.mkdir(parents=True, exist_ok=True)
        ckpt.write_json(path / "policy_config.json", {"kind": KIND, "planner": self.config.to_dict()})
        self.backbone.config.to_json_file(str(path / "config.json"))
        ckpt.save_tensors(path / "model.safetensors", ckpt.unique_state_dict(self))
        self.tokenizer.save_pretrained(str(path))
        ckpt.write_json(path / "training_config.json", training_config or {})
        ckpt.write_json(path / "data_hashes.json", data_hashes or {})
        ckpt.write_manifest(path, KIND)
        return path

    @classmethod
    def from_pretrained(cls, directory: str | Path) -> PlanningPolicy:
        """Load a checkpoint written by save_pretrained; raises CheckpointError on anything wrong."""
        path = ckpt.verify_directory(directory, KIND, REQUIRED_FILES)
        meta = ckpt.read_json(path / "policy_config.json")
        try:
            config = PlannerConfig.from_dict(meta["planner"])
            backbone = GPT2LMHeadModel(GPT2Config.from_json_file(str(path / "config.json")))
            tokenizer = PreTrainedTokenizerFast.from_pretrained(str(path))
            policy = cls(config, backbone, tokenizer)
        except (KeyError, ValueError, TypeError, OSError) as exc:
            raise ckpt.CheckpointError(f"{path}: config mismatch or invalid config ({exc})") from exc
        ckpt.load_into(policy, ckpt.load_tensors(path / "model.safetensors"), path)
        backbone.tie_weights()
        return policy.eval()
