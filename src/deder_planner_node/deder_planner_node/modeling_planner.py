"""Planning-policy Φ_P on GPT-2 (paper §4.2): rationale set R -> plan string a, trained with L_Plan."""

from __future__ import annotations

from collections.abc import Collection, Sequence

import torch
from deder_msgs_py.prompts import NEXT_ACTION_SLOT, planner_input
from deder_pretrained.likelihood import IGNORE_INDEX, sequence_log_likelihood
from deder_pretrained.policy import PretrainedPolicy
from transformers import GPT2LMHeadModel, PreTrainedTokenizerFast

from deder_planner_node import fast_gpt2
from deder_planner_node.beam_search import ranked_beam_search
from deder_planner_node.configuration_planner import PlannerConfig
from deder_planner_node.plan_grammar import build_trie, plan_token_ids, plans_trie

#: The widest search the no-progress guard tries before it gives up and returns the unguarded best.
GUARD_MAX_BEAMS = 64


def _reasoned_end(rationales: Sequence[str]) -> bool:
    """Whether Φ_R's next-action rationale says ``End`` (true when the set has no such slot)."""
    if len(rationales) <= NEXT_ACTION_SLOT:
        return True
    words = rationales[NEXT_ACTION_SLOT].split()
    return bool(words) and words[0].lower() == "end"


class PlanningPolicy(PretrainedPolicy):
    """Φ_P: the rationale set of a step -> one Table A.6 plan string."""

    kind = "planning_policy"
    config_key = "planner"
    config_class = PlannerConfig
    backbone_class = GPT2LMHeadModel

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
        # "fast": fast_gpt2.teacher_forced_logits for L_Plan; "hf": the HF-module pass it is tested against.
        self.loss_impl = "fast"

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
        if self.loss_impl == "fast" and fast_gpt2.trains_exactly(self.backbone) and longest <= self.backbone.config.n_positions:
            logits = fast_gpt2.teacher_forced_logits(self.backbone, ids)[:, :-1]  # predicts token t+1
        else:  # HF's modules: dropout (pretrained gpt2), or the reference the compact pass is tested against
            logits = self.backbone(input_ids=ids, attention_mask=attn).logits[:, :-1]
        return sequence_log_likelihood(logits, lab[:, 1:])

    def plan_loss(self, rationale_sets: Sequence[Sequence[str]], plans: Sequence[str]) -> torch.Tensor:
        """L_Plan = -E[log Φ_P(a | R)]."""
        return -self.plan_log_likelihood(rationale_sets, plans).mean()

    @torch.no_grad()
    def generate(
        self, rationales: Sequence[str], allowed_objects: set[str] | None = None, avoid: Collection[str] = (),
        num_beams: int | None = None, max_new_tokens: int | None = None, avoid_futile_repeat: bool | None = None,
        afford: Collection[str] | None = None,
    ) -> str:  # fmt: skip
        """Φ_P(R): beam search; with ``allowed_objects`` only grammatical plans over those names, and
        with ``afford`` only those plans (the ones the KG says can succeed now, ``deder_kg_node.affordance``;
        ignored without ``allowed_objects`` or when empty): the best grammatical plan when it is one of
        them, else the best of them.

        ``num_beams``, ``max_new_tokens``, ``avoid_futile_repeat``: this call's decoding settings (None:
        the config's), so a node can change them at run time without touching the policy.

        With the config's no-progress guard on (``avoid_futile_repeat``), a hypothesis in ``avoid``
        (plans that made no progress, ``EpisodeKG.futile``), or ``End`` while Φ_R's next-action
        rationale is not (ending early gives up the task), is rejected inside the search: it takes no
        beam slot, so the answer is the best plan outside them, with a trie the next-best admissible
        one even when every first-ranked beam was banned (the search widens, up to GUARD_MAX_BEAMS
        beams, until one is found). Only if no plan at all is left does the unguarded best come back.
        """
        width = self.config.num_beams if num_beams is None else num_beams
        budget = self.config.max_new_tokens if max_new_tokens is None else max_new_tokens
        guard = self.config.avoid_futile_repeat if avoid_futile_repeat is None else avoid_futile_repeat
        for name, value in (("num_beams", width), ("max_new_tokens", budget)):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"PlanningPolicy.generate: {name} must be a positive int, got {value!r}")
        with self.evaluating():
            wide = build_trie(self.tokenizer, allowed_objects) if allowed_objects is not None else None
            afforded = {a.strip() for a in afford or ()} if allowed_objects is not None else set()
            if not afforded:
                return self._search(rationales, wide, width, budget, guard, avoid)
            # The plan Φ_P prefers over the whole grammar when the KG affords it; else the best afforded
            # one. (A beam search over the afforded plans alone can lose the preferred plan: fewer short
            # hypotheses finish first and stop the search before it.)
            preferred = self._search(rationales, wide, width, budget, guard, avoid)
            if preferred in afforded:
                return preferred
            return self._search(rationales, plans_trie(self.tokenizer, afforded), width, budget, guard, avoid)

    def _search(self, rationales: Sequence[str], trie, width: int, budget: int, guard: bool,
                avoid: Collection[str]) -> str:  # fmt: skip
        """One guarded beam search over ``trie`` (None: free decoding), as :meth:`generate` describes."""
        search = lambda beams, reject=None: ranked_beam_search(  # noqa: E731
            self.backbone, self.prompt_ids(rationales), self.tokenizer.eos_token_id,
            beams, budget, trie, reject,
        )  # fmt: skip
        decode = lambda ids: self.tokenizer.decode(ids, skip_special_tokens=True).strip()  # noqa: E731
        if guard:
            banned = {a.strip() for a in avoid}
            if not _reasoned_end(rationales):
                banned.add("End")
            beams = width
            while beams <= GUARD_MAX_BEAMS:  # wider until a plan outside the banned ones is found
                ranked = search(beams, lambda ids: decode(ids) in banned)
                if ranked:
                    return decode(ranked[0])
                beams *= 4
        return decode(search(width)[0])

