"""Fixtures of the ROS tests: one tiny checkpoint per session and a private domain id per test."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from ros_harness import build_tiny_checkpoint

from deder_training.ros.graph_client import ros_env


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One tiny DederPolicy checkpoint shared by every ROS test of the session."""
    return build_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "policy")


@pytest.fixture
def domain_env() -> dict[str, str]:
    """A localhost-only environment with a domain id of its own."""
    return ros_env(random.randint(101, 200))
