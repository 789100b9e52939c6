"""Fixtures of the Φ_R tests: synthetic D_Rtn rows, their domain tokenizer, small seeded policies."""

import pytest
import torch
from deder_reasoner_node.configuration_reasoner import ReasonerConfig
from deder_reasoner_node.synthetic_steps import synthetic_records
from deder_training.model_sizes import build_reasoning_policy
from deder_training.tokenization import tokenizer_from_records


@pytest.fixture(scope="session")
def records():
    return synthetic_records(n_episodes=6, seed=0)


@pytest.fixture(scope="session")
def tokenizer(records):
    return tokenizer_from_records(records)


@pytest.fixture
def make_reasoner(tokenizer):
    """Build a tiny Φ_R from config; short prompts and budgets keep the tests fast on 2 cores."""
    torch.set_num_threads(1)

    def make(**overrides):
        cfg = ReasonerConfig(**{"prompt_length": 4, "max_new_tokens": 6, **overrides})
        return build_reasoning_policy("tiny", tokenizer, cfg, seed=0)

    return make
