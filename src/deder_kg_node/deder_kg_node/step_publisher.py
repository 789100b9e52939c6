"""kg_node's output side: the steps ``StepServer`` serves published as ``/deder/kg`` messages, counted on
``/diagnostics``, and the goal an episode goes on under reported (the health field ``goal`` and one log
line when an instruction is read as a goal template, or when the KG grounds the goal's lamp or receptacle
on the room)."""

from __future__ import annotations

import json
from typing import Any

from deder_msgs_py.schemas import PayloadError
from deder_msgs_py.topics import KG_TOPIC, OBSERVATION_TOPIC
from deder_ros_common.local_handoff import HANDOFF

from deder_kg_node.sequencer import Drop
from deder_kg_node.step_server import Rejection
from deder_msgs_py import typed


def count_drops(node: Any, drops: list[Drop]) -> None:
    """Count each dropped message on /diagnostics under its reason (``dropped[<kind>]``)."""
    for drop in drops:
        node.health.drop(drop.kind, drop.detail)


def read_goal(node: Any, goal: str | None) -> None:
    """Report the goal template the instruction was read as (None: none was read): by the first plan's
    goal rationale, or at the episode's start by the learned reader (``goal_reading`` on /diagnostics then
    holds its slots, their probabilities and what the room settled)."""
    if goal is not None:
        node.health.extra["goal"] = goal
        reading = node.server.reading
        detail = f" ({_reading_text(reading.summary())})" if reading is not None else ""
        node.get_logger().info(f"episode {node.episode}: the instruction reads as {goal!r}{detail}; going on under it")
        _report_reading(node)


def _reading_text(summary: dict) -> str:
    probs = ", ".join(f"{k} {v:.2f}" for k, v in summary["probs"].items())
    settled = "; ".join(f"{d['slot']} {d['read']} ({d['prob']:.2f}) -> {d['value']}" for d in summary["settled"])
    return f"{summary['reader']} reader, probabilities {probs}" + (f"; settled on the room: {settled}" if settled else "")


def _report_reading(node: Any) -> None:
    if node.server.reading is not None:
        node.health.extra["goal_reading"] = json.dumps(node.server.reading.summary(), sort_keys=True)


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
            # Single-process stack: to the reasoner and planner in this process, then to the topic (measured
            # the faster order here; the reasoner's rationales go the other way round, docs/RESULTS.md).
            HANDOFF.deliver(KG_TOPIC, out)
            node.pub.publish(msg)
            node.steps.published(out.step)
            node.health.served(out.latency_ms)
            node.health.extra["step"] = str(out.step)
            if "goal" in node.health.extra and out.task != node.health.extra["goal"]:  # EpisodeKG grounded it
                node.health.extra["goal"] = out.task
                reading = node.server.reading
                how = f" ({_reading_text(reading.summary())})" if reading is not None else ""
                node.get_logger().info(f"episode {node.episode}: the goal takes the lamp or receptacle the room "
                                       f"has: {out.task!r}{how}")
                _report_reading(node)
