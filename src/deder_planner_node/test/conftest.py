"""Fixtures of the Φ_P tests: synthetic D_Rtn rows, their domain tokenizer, a small seeded planner."""

import pytest
import torch

from deder_training.data.synthetic_steps import synthetic_records
from deder_training.learning.model_sizes import build_planning_policy
from deder_training.learning.tokenization import tokenizer_from_records


@pytest.fixture(scope="session")
def plan_records():
    return synthetic_records(n_episodes=6, seed=1)


@pytest.fixture(scope="session")
def plan_tokenizer(plan_records):
    return tokenizer_from_records(plan_records)


@pytest.fixture
def make_planner(plan_tokenizer):
    torch.set_num_threads(1)
    return lambda seed=0: build_planning_policy("tiny", plan_tokenizer, seed=seed)
