"""Session-wide test settings: offline hubs and a private, machine-local ROS graph."""

import os
import random

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
# Discovery traffic must never leave this machine; a random domain keeps parallel runs apart.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))


import pytest  # noqa: E402 - after the environment above, which must come before any hub import


@pytest.fixture(scope="session")
def smollm2_lm():
    """SmolLM2-135M-Instruct in process (``compare.lm.LocalLM``), loaded once per test session: the same
    object the language-planner rows of ``deder compare`` use in this process (``LMSettings().load()``)."""
    from deder_training.compare.harness import LMSettings

    return LMSettings().load()
