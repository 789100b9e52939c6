"""ReasonerNode: Φ_R on each retrieved subgraph: ``/deder/kg`` in, ``/deder/rationales`` out.

The subscription (a reentrant group) validates and parks the newest KG in a slot; Φ_R runs in its own
callback group (``ros_glue.InferenceLane``: entered directly when idle, else dispatched by the executor
when it frees), so a slow generate never blocks receipt and an older KG that was still waiting when a
newer one arrived is dropped as stale (and counted).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from deder_interfaces.msg import KnowledgeGraph as KnowledgeGraphMsg
from deder_interfaces.msg import RationaleSet as RationaleSetMsg

from deder_msgs_py import ros_glue, typed
from deder_msgs_py.prompts import QUERY_NAMES, format_subgraph
from deder_msgs_py.ros_glue import LatestSlot, ParamSpec, StartupError
from deder_msgs_py.schemas import PayloadError, RationaleSet
from deder_msgs_py.topics import KG_TOPIC, RATIONALES_TOPIC

PARAMETERS = {
    "checkpoint": ParamSpec("", lambda v: None if isinstance(v, str) and v else "expected a checkpoint directory",
                            "ReasoningPolicy save_pretrained directory", read_only=True),
    "device": ParamSpec("cpu", ros_glue.device_name, "torch device", read_only=True),
    "torch_threads": ParamSpec(1, ros_glue.positive_int, "intra-op CPU threads for torch", read_only=True),
    "diagnostics_period_s": ParamSpec(1.0, ros_glue.positive_float, "period of /diagnostics reports"),
}


def generation_parameters(policy: object) -> dict[str, ParamSpec]:
    """Decoding settings, declared after loading so their defaults are the checkpoint's own."""
    # Φ_R decodes greedily (one batched call for the m slots); only the length is a runtime knob.
    return {"max_new_tokens": ParamSpec(policy.config.max_new_tokens, ros_glue.positive_int,
                                        "most tokens generated per rationale (default: the checkpoint's)")}


def load_reasoner(params: dict) -> tuple[object, str]:
    """Φ_R from its save_pretrained directory (verified against its manifest) and its identity string.

    Raises:
        CheckpointError: missing, corrupt or mismatched checkpoint (a RuntimeError).
    """
    import torch

    from deder_msgs_py.hashing import sha256_file
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    torch.set_num_threads(params["torch_threads"])
    policy = ReasoningPolicy.from_pretrained(params["checkpoint"]).to(params["device"])
    digest = sha256_file(Path(params["checkpoint"]) / "manifest.json")[:12]
    return policy, f"{Path(params['checkpoint']).resolve()}@{digest}"


class ReasonerNode(Node):
    """Generates the m rationales of one step with a single batched Φ_R call."""

    def __init__(self) -> None:
        super().__init__("reasoner_node")
        self.params = ros_glue.declare_parameters(self, PARAMETERS)
        try:
            self.policy, identity = load_reasoner(self.params)
        except (OSError, ValueError, RuntimeError, KeyError, AssertionError) as err:
            raise StartupError(f"reasoner checkpoint {self.params['checkpoint']!r}: {err}") from err
        ros_glue.declare_parameters(self, generation_parameters(self.policy), self.params)
        self.health = ros_glue.NodeHealth(
            self, identity, self.params["diagnostics_period_s"], MutuallyExclusiveCallbackGroup()
        )
        self.slot = LatestSlot()
        self.pub = self.create_publisher(RationaleSetMsg, RATIONALES_TOPIC, ros_glue.qos_profile(RATIONALES_TOPIC))
        self.lane = ros_glue.InferenceLane(self, self.infer, self.slot.pending)
        self.health.add_source(self.lane.counts)
        self.create_subscription(KnowledgeGraphMsg, KG_TOPIC, self.on_kg, ros_glue.qos_profile(KG_TOPIC),
                                 callback_group=self.lane.receipt)
        self.get_logger().info(f"ready: {identity}")

    def on_kg(self, msg: KnowledgeGraphMsg) -> None:
        """Validate a KG message and park it for inference."""
        try:
            kg = typed.from_msg(msg, "kg")
        except PayloadError as err:
            self.health.reject(KG_TOPIC, err.reason)
            return
        if not kg.task.strip():
            self.health.reject(KG_TOPIC, "field 'task': empty; Φ_R needs the task description")
            return
        dropped = self.slot.offer(kg.episode, kg.step, kg)
        if dropped:
            self.health.drop(dropped, f"kg episode {kg.episode} step {kg.step}")
        self.lane.kick()

    def infer(self) -> None:
        """Φ_R on the newest parked KG, then publish its RationaleSet."""
        kg = self.slot.take()
        if kg is None:
            return
        started = time.perf_counter()
        # Transport and queueing since kg_node published (stamp = the observation's arrival there).
        waited_ms = max(0.0, (time.time() - kg.stamp) * 1000.0 - kg.latency_ms) if kg.stamp > 0 else 0.0
        try:
            self.policy.config.max_new_tokens = self.params["max_new_tokens"]
            rationales = self.policy.generate(kg.task, format_subgraph(kg.triples))
        except Exception as err:  # noqa: BLE001 - no single input may take the node down
            self.health.reject(KG_TOPIC, f"Φ_R failed: {type(err).__name__}: {err}")
            return
        latency_ms = (time.perf_counter() - started) * 1000.0
        out = RationaleSet(
            episode=kg.episode, step=kg.step, rationales=list(rationales), task=kg.task, stamp=kg.stamp,
            latency_ms=latency_ms, latencies_ms={"kg": kg.latency_ms, "wait_reasoner": waited_ms},
            queries=list(QUERY_NAMES[:len(rationales)]) if len(rationales) <= len(QUERY_NAMES) else [],
        )
        try:
            msg = typed.to_msg(out)
        except PayloadError as err:
            self.health.reject(KG_TOPIC, f"rationales not encodable: {err.reason}")
            return
        self.pub.publish(msg)
        self.health.served(latency_ms)


def main(args: list[str] | None = None) -> None:
    """``ros2 run deder_reasoner_node reasoner_node`` / ``python -m deder_reasoner_node.reasoner_node``."""
    ros_glue.exit_with(ros_glue.run_nodes([ReasonerNode], args if args is not None else sys.argv))


if __name__ == "__main__":
    main()
