"""A burst of observations into a running episode, on a stack of its own (no earlier test's episodes in
kg_node's counts): every one reaches kg_node and is served, folded into the graph, refused or dropped
under a named reason on /diagnostics, exactly."""

from __future__ import annotations

import os
import random
import time
from pathlib import Path

import pytest

from deder_training.ros.bringup import Bringup, stack_overrides
from deder_training.ros.graph_client import StackClient, ros_env, wait_until

pytestmark = [pytest.mark.ros, pytest.mark.slow]
OBSERVATION_FATES = ("folded", "overflow", "episode_ended", "stale")  # kg_node's dropped[...] kinds of an observation
SENT = 1000
RATE_HZ = 100.0


def _counts(kg: dict[str, str]) -> dict[str, int]:
    fates = {k: int(kg.get(f"dropped[{k}]", "0")) for k in OBSERVATION_FATES}
    return {"received": int(kg.get("observations_received", "0")), "served": int(kg.get("served", "0")),
            "rejected": int(kg.get("rejected[/deder/observation]", "0")),
            "queued": int(kg.get("observations_queued", "0")), **fates}


def _accounted(c: dict[str, int]) -> int:
    return c["served"] + c["rejected"] + sum(c[k] for k in OBSERVATION_FATES)


def test_a_burst_of_observations_is_folded_or_counted_every_one(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """1,000 observations at 100 msg/s (every 97th empty, so refused) after the episode's first step: all
    received (the middleware drops none), and served + refused + folded + dropped = sent, exactly."""
    from deder_msgs_py.topics import REPORT_OUTCOME_SERVICE

    from deder_interfaces.srv import ReportOutcome
    from deder_training.sim.env import AlfredEnv
    from deder_training.sim.procgen import generate_tasks

    domain = int(os.environ.get("DEDER_TEST_DOMAIN", random.randint(101, 232)))
    task = generate_tasks(1, seed=5)[0]
    env = AlfredEnv(task)
    texts = [env.reset()] + [env.step(p).observation for p in env.admissible_plans()[:9]]
    with Bringup(overrides=stack_overrides(tiny_checkpoint), env=ros_env(domain), log_dir=tmp_path) as up:
        client = StackClient("test_burst_client", domain_id=domain)
        try:
            client.wait_for_stack(90.0)
            episode = client.start_episode(task.description)
            client.publish_observation(texts[0])
            client.wait_reply(episode, 0, 60.0)  # a running episode
            start = time.monotonic()
            for i in range(SENT):  # paced on the clock
                client.publish_observation(texts[i % len(texts)] if i % 97 else "")
                time.sleep(max(0.0, start + (i + 1) / RATE_HZ - time.monotonic()))
            total = SENT + 1
            client.wait_diagnostics(lambda d: _counts(d["kg_node"])["received"] >= total, 60.0)
            outcomes = client.node.create_client(ReportOutcome, REPORT_OUTCOME_SERVICE)  # ends the episode
            assert outcomes.wait_for_service(timeout_sec=10.0)
            future = outcomes.call_async(ReportOutcome.Request(episode=episode, success=False))
            wait_until(future.done, 30.0, "the outcome report")
            assert future.result().accepted, future.result().message
            client.wait_diagnostics(lambda d: _accounted(_counts(d["kg_node"])) >= total
                                    and _counts(d["kg_node"])["queued"] == 0, 60.0)
            after = _counts(client.diagnostics["kg_node"])
        finally:
            client.close()
        assert not up.failed()
    assert after["received"] == total, after  # nothing lost in the middleware
    assert _accounted(after) == total, after  # every one served, refused, folded or dropped, exactly
    assert after["rejected"] == len(range(0, SENT, 97)) and after["folded"] > 0, after
