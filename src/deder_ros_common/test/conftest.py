"""Fixtures of deder_ros_common's rclpy tests: a private localhost graph, and nodes and a handoff_executor on it."""

from __future__ import annotations

import random
import time

import pytest


@pytest.fixture
def private_context(monkeypatch):
    """An initialised rclpy context on a private localhost graph (discovery stays on this machine, in a
    domain of its own: these tests run outside tests/'s conftest); shut down after the test."""
    import rclpy
    from deder_ros_common.entry import shutdown_quietly

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(random.randint(101, 200)))
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        shutdown_quietly(context)


@pytest.fixture
def node_and_executor(private_context):
    """A node without parameter services on the private context and a 3-thread handoff_executor."""
    import rclpy
    from deder_ros_common.executor import handoff_executor

    node = rclpy.create_node("glue_test", context=private_context, start_parameter_services=False)
    executor = handoff_executor(3, context=private_context)
    executor.add_node(node)
    yield node, executor
    executor.shutdown()
    node.destroy_node()


@pytest.fixture
def make_node(private_context):
    """``make_node(**overrides)``: a plain node on the private context with those parameter overrides."""
    import rclpy
    from rclpy.parameter import Parameter

    nodes = []

    def make(**overrides):
        nodes.append(rclpy.create_node("params_test", context=private_context, start_parameter_services=False,
                                       parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]))
        return nodes[-1]

    yield make
    for node in nodes:
        node.destroy_node()


@pytest.fixture
def spin_until():
    """``spin_until(executor, condition, timeout_s=10.0)``: spin_once until ``condition()`` holds."""

    def spin(executor, condition, timeout_s: float = 10.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            assert time.monotonic() < deadline, "condition not reached"
            executor.spin_once(timeout_sec=0.1)

    return spin
