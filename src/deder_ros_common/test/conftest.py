"""Fixtures of deder_ros_common's rclpy tests: a node and a handoff_executor on a private localhost graph."""

from __future__ import annotations

import random
import time

import pytest


@pytest.fixture
def node_and_executor(monkeypatch):
    """A node without parameter services on a private context and a 3-thread handoff_executor."""
    import rclpy
    from deder_ros_common.entry import shutdown_quietly
    from deder_ros_common.executor import handoff_executor

    # Discovery stays on this machine, in a domain of its own (these tests run outside tests/'s conftest).
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(random.randint(101, 200)))
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("glue_test", context=context, start_parameter_services=False)
        executor = handoff_executor(3, context=context)
        executor.add_node(node)
        yield node, executor
        executor.shutdown()
        node.destroy_node()
    finally:
        shutdown_quietly(context)


@pytest.fixture
def spin_until():
    """``spin_until(executor, condition, timeout_s=10.0)``: spin_once until ``condition()`` holds."""

    def spin(executor, condition, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline, "condition not reached"
            executor.spin_once(timeout_sec=0.1)

    return spin
