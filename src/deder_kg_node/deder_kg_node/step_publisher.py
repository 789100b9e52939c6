"""kg_node's output side: the steps ``StepServer`` serves published as ``/deder/kg`` messages, counted on
``/diagnostics``, and the goal an episode goes on under reported (the health field ``goal`` and one log
line when an instruction is read as a goal template, or when the KG grounds the goal's lamp or receptacle
on the room)."""

from __future__ import annotations

from typing import Any

from deder_msgs_py.schemas import PayloadError
from deder_msgs_py.topics import OBSERVATION_TOPIC

from deder_kg_node.sequencer import Drop
from deder_kg_node.step_server import Rejection
from deder_msgs_py import typed


def count_drops(node: Any, drops: list[Drop]) -> None:
    """Count each dropped message on /diagnostics under its reason (``dropped[<kind>]``)."""
    for drop in drops:
        node.health.drop(drop.kind, drop.detail)


def read_goal(node: Any, goal: str | None) -> None:
    """Report the goal template the first plan read the instruction as (None: none was read)."""
    if goal is not None:
        node.health.extra["goal"] = goal
        node.get_logger().info(f"episode {node.episode}: the instruction reads as {goal!r}; going on under it")


def publish_ready(node: Any) -> None:
    """Publish every step ``node.server`` can serve now, in order; count drops and rejections."""
    for out in node.server.serve(node.config()):
        if isinstance(out, Drop):
            node.health.drop(out.kind, out.detail)
        elif isinstance(out, Rejection):
            node.health.reject(OBSERVATION_TOPIC, out.reason)
        else:
            try:
                msg = typed.to_msg(out)
            except PayloadError as err:  # e.g. an observation naming an object longer than a triple allows
                node.health.reject(OBSERVATION_TOPIC, f"subgraph not encodable: {err.reason}")
                continue
            node.pub.publish(msg)
            node.steps.published(out.step)
            node.health.served(out.latency_ms)
            node.health.extra["step"] = str(out.step)
            if "goal" in node.health.extra and out.task != node.health.extra["goal"]:  # EpisodeKG grounded it
                node.health.extra["goal"] = out.task
                node.get_logger().info(f"episode {node.episode}: the goal takes the lamp or receptacle the room "
                                       f"has: {out.task!r}")
