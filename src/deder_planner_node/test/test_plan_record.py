"""planner_node's per-step record without ROS: every stage's latency, the wait between stages."""

from __future__ import annotations

import pytest
from deder_msgs_py.schemas import RationaleSet
from deder_planner_node.plan_record import plan_record, waited_ms


def test_the_record_carries_every_stage_and_the_wait_for_the_planner() -> None:
    rset = RationaleSet(episode=2, step=5, rationales=["a", "b"], stamp=100.0, latency_ms=30.0,
                        latencies_ms={"kg": 20.0})
    wait = waited_ms(rset, now=100.2)  # 200 ms since the observation, 50 of them in kg and Φ_R
    assert wait == pytest.approx(150.0)
    info = plan_record(rset, "GotoLocation Desk", planner_ms=12.0, wait_ms=wait)
    assert (info.episode, info.step, info.plan, info.rationales, info.stamp) == (2, 5, "GotoLocation Desk",
                                                                                ["a", "b"], 100.0)
    assert info.latencies_ms == {"kg": 20.0, "reasoner": 30.0, "wait_planner": pytest.approx(150.0), "planner": 12.0}
    assert rset.latencies_ms == {"kg": 20.0}  # the set itself is left as it came


def test_no_stamp_no_wait_and_a_clock_behind_is_no_negative_wait() -> None:
    assert waited_ms(RationaleSet(episode=0, step=0, rationales=["a"]), now=5.0) == 0.0
    assert waited_ms(RationaleSet(episode=0, step=0, rationales=["a"], stamp=10.0, latency_ms=40.0), now=10.01) == 0.0
