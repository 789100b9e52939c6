"""Rationale dataset construction (paper §4.1, Algorithm 2): D_exp -> D_Rtn through a teacher, the
retriever F over the growing D_Rtn, the m = 7 RL-specific queries and a self-critic."""

from __future__ import annotations

from deder_training.rationales.build import build_rationale_dataset, format_summary
from deder_training.rationales.critic import LLMCritic, RuleCritic, Verdict, make_critic
from deder_training.rationales.rationale_config import RationaleConfig
from deder_training.rationales.retriever import ExampleRetriever
from deder_training.rationales.seed_examples import SEED_EXAMPLES

__all__ = [
    "SEED_EXAMPLES",
    "ExampleRetriever",
    "LLMCritic",
    "RationaleConfig",
    "RuleCritic",
    "Verdict",
    "build_rationale_dataset",
    "format_summary",
    "make_critic",
]
