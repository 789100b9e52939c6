"""ReasonerNode: Φ_R on each retrieved subgraph: ``/deder/kg`` in, ``/deder/rationales`` out.

A managed (lifecycle) node (``deder_ros_common.managed_policy.ManagedPolicyNode``): configure loads and
verifies the checkpoint and declares the decoding parameters, activate subscribes to ``/deder/kg`` and
serves, deactivate stops serving, cleanup drops the model. With ``autostart`` true (the default) it
configures and activates itself at start-up, and a bad checkpoint ends the process with exit code 1;
``deder up`` and the launch file start it with ``autostart:=false`` and drive the transitions (docs/ros.md,
"Managed (lifecycle) nodes").

The subscription (a reentrant group) validates and parks the newest KG in a slot; Φ_R runs in its own
callback group (``deder_ros_common.lane.InferenceLane``: entered directly when idle, else dispatched by the
executor when it frees), so a slow generate never blocks receipt and an older KG that was still waiting
when a newer one arrived is dropped as stale (and counted).
"""

from __future__ import annotations

import sys
import time

from deder_msgs_py.prompts import QUERY_NAMES, format_subgraph
from deder_msgs_py.schemas import KnowledgeGraph, PayloadError, RationaleSet
from deder_msgs_py.topics import KG_TOPIC, RATIONALES_TOPIC
from deder_ros_common.entry import exit_with, run_nodes
from deder_ros_common.local_handoff import HANDOFF
from deder_ros_common.managed_policy import ManagedPolicyNode, policy_parameters
from deder_ros_common.param_spec import ParamSpec, positive_int
from deder_ros_common.qos import qos_profile

from deder_interfaces.msg import KnowledgeGraph as KnowledgeGraphMsg
from deder_interfaces.msg import RationaleSet as RationaleSetMsg
from deder_msgs_py import typed

PARAMETERS = policy_parameters("ReasoningPolicy save_pretrained directory")


class ReasonerNode(ManagedPolicyNode):
    """Generates the m rationales of one step with a single batched Φ_R call."""

    checkpoint_kind = "reasoner"

    def __init__(self, **kwargs: object) -> None:
        super().__init__("reasoner_node", PARAMETERS, **kwargs)
        self.pub = None
        self.start()

    def policy_class(self) -> type:
        """Φ_R's class (imported at configure: torch and transformers load with the checkpoint)."""
        from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

        return ReasoningPolicy

    def decoding_parameters(self, policy: object) -> dict[str, ParamSpec]:
        """Φ_R decodes greedily (one batched call for the m slots); only the length is a runtime knob."""
        return {"max_new_tokens": ParamSpec(policy.config.max_new_tokens, positive_int,
                                            "most tokens generated per rationale (default: the checkpoint's)")}

    def create_outputs(self) -> None:
        """The /deder/rationales lifecycle publisher."""
        self.pub = self.create_lifecycle_publisher(RationaleSetMsg, RATIONALES_TOPIC, qos_profile(RATIONALES_TOPIC))

    def subscribe(self) -> None:
        """/deder/kg, received in the lane's reentrant group (and handed over by kg_node in one process)."""
        self.create_subscription(KnowledgeGraphMsg, KG_TOPIC, self.on_kg, qos_profile(KG_TOPIC),
                                 callback_group=self.lane.receipt)
        self.take_handoff(KG_TOPIC, self.accept_kg)

    def release_outputs(self) -> None:
        """Destroy the publisher."""
        if self.pub is not None:
            self.destroy_lifecycle_publisher(self.pub)
        self.pub = None

    def on_kg(self, msg: KnowledgeGraphMsg) -> None:
        """Validate a KG message and park it for inference (unless kg_node handed it over already)."""
        if self.handed_copy(KG_TOPIC, msg):
            return
        try:
            kg = typed.from_msg(msg, "kg")
        except PayloadError as err:
            self.health.reject(KG_TOPIC, err.reason)
            return
        self.accept_kg(kg)

    def accept_kg(self, kg: KnowledgeGraph, handed: bool = False) -> None:
        """Park a validated KG; the lane runs Φ_R on it (on the lane's own thread when another node's
        callback ``handed`` it over)."""
        if not kg.task.strip():
            self.health.reject(KG_TOPIC, "field 'task': empty; Φ_R needs the task description")
            return
        dropped = self.slot.offer(kg.episode, kg.step, kg)
        if dropped:
            self.health.drop(dropped, f"kg episode {kg.episode} step {kg.step}")
        self.lane.kick(handed)

    def infer(self) -> None:
        """Φ_R on the newest parked KG, then publish its RationaleSet."""
        kg = self.slot.take()
        if kg is None:
            return
        started = time.perf_counter()
        # Transport and queueing since kg_node published (stamp = the observation's arrival there).
        waited_ms = max(0.0, (time.time() - kg.stamp) * 1000.0 - kg.latency_ms) if kg.stamp > 0 else 0.0
        policy, pub = self.policy, self.pub  # a cleanup may drop them; this inference keeps its own
        if policy is None or pub is None:
            return
        try:
            rationales = policy.generate(kg.task, format_subgraph(kg.triples), self.params["max_new_tokens"])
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
        pub.publish(msg)  # a lifecycle publisher: dropped unless the node is active
        HANDOFF.deliver(RATIONALES_TOPIC, out)  # then to the planner in this process (single-process stack)
        self.health.served(latency_ms)


def main(args: list[str] | None = None) -> None:
    """``ros2 run deder_reasoner_node reasoner_node`` / ``python -m deder_reasoner_node.reasoner_node``."""
    exit_with(run_nodes([ReasonerNode], args if args is not None else sys.argv))


if __name__ == "__main__":
    main()
