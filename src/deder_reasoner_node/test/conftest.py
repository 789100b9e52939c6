"""Fixtures of the Φ_R tests: synthetic D_Rtn rows, their domain tokenizer, small seeded policies.

A randomly initialised T5 with tied embeddings only copies its start token (every rationale comes out
empty), which would make output-equality tests vacuous; ``make_reasoner(trained=True)`` therefore
starts from a Φ_R fitted for a few steps, whose rationales are real words of varying length.
"""

import pytest
import torch
from deder_reasoner_node.configuration_reasoner import ReasonerConfig

from deder_training.data.synthetic_steps import synthetic_records
from deder_training.learning.distill import DistillConfig, train_reasoning_policy
from deder_training.learning.model_sizes import build_reasoning_policy
from deder_training.learning.tokenization import tokenizer_from_records

BASE = {"prompt_length": 4, "max_new_tokens": 6}


@pytest.fixture(scope="session")
def records():
    return synthetic_records(n_episodes=6, seed=0)


@pytest.fixture(scope="session")
def tokenizer(records):
    return tokenizer_from_records(records)


@pytest.fixture(scope="session")
def trained_state(records, tokenizer):
    torch.set_num_threads(1)
    cfg = DistillConfig(reasoner_steps=12, batch_size=4, lr=3e-3, progress=False, reasoner=ReasonerConfig(**BASE))
    return train_reasoning_policy(records, cfg, tokenizer).state_dict()


@pytest.fixture
def make_reasoner(tokenizer, trained_state):
    """Build a tiny Φ_R from config; short prompts and budgets keep the tests fast on 2 cores."""
    torch.set_num_threads(1)

    def make(trained: bool = False, **overrides):
        policy = build_reasoning_policy("tiny", tokenizer, ReasonerConfig(**{**BASE, **overrides}), seed=0)
        if trained:
            own = policy.state_dict()
            policy.load_state_dict({k: v for k, v in trained_state.items() if k in own and own[k].shape == v.shape}, strict=False)
        return policy

    return make
