"""ReasonerNode: Φ_R on each retrieved subgraph: ``/deder/kg`` in, ``/deder/rationales`` out.

A managed (lifecycle) node: configure loads and verifies the checkpoint and declares the decoding
parameters, activate subscribes to ``/deder/kg`` and serves, deactivate stops serving, cleanup drops the
model. With ``autostart`` true (the default) it configures and activates itself at start-up, and a bad
checkpoint ends the process with exit code 1; ``deder up`` and the launch file start it with
``autostart:=false`` and drive the transitions (docs/ros.md, "Managed (lifecycle) nodes").

The subscription (a reentrant group) validates and parks the newest KG in a slot; Φ_R runs in its own
callback group (``ros_glue.InferenceLane``: entered directly when idle, else dispatched by the executor
when it frees), so a slow generate never blocks receipt and an older KG that was still waiting when a
newer one arrived is dropped as stale (and counted).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from deder_msgs_py.prompts import QUERY_NAMES, format_subgraph
from deder_msgs_py.ros_glue import LatestSlot, ParamSpec, StartupError
from deder_msgs_py.schemas import PayloadError, RationaleSet
from deder_msgs_py.topics import KG_TOPIC, RATIONALES_TOPIC
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from deder_interfaces.msg import KnowledgeGraph as KnowledgeGraphMsg
from deder_interfaces.msg import RationaleSet as RationaleSetMsg
from deder_msgs_py import ros_glue, typed

PARAMETERS = {  # declared at construction; the checkpoint itself is checked by configure
    "checkpoint": ParamSpec("", lambda v: None if isinstance(v, str) else "expected a checkpoint directory",
                            "ReasoningPolicy save_pretrained directory", read_only=True),
    "device": ParamSpec("cpu", ros_glue.device_name, "torch device", read_only=True),
    "torch_threads": ParamSpec(1, ros_glue.positive_int, "intra-op CPU threads for torch", read_only=True),
    "diagnostics_period_s": ParamSpec(1.0, ros_glue.positive_float, "period of /diagnostics reports"),
    "autostart": ParamSpec(True, ros_glue.boolean, "configure and activate at start-up (false: wait for a lifecycle manager)",
                           read_only=True),
}


def generation_parameters(policy: object) -> dict[str, ParamSpec]:
    """Decoding settings, declared after loading so their defaults are the checkpoint's own."""
    # Φ_R decodes greedily (one batched call for the m slots); only the length is a runtime knob.
    return {"max_new_tokens": ParamSpec(policy.config.max_new_tokens, ros_glue.positive_int,
                                        "most tokens generated per rationale (default: the checkpoint's)")}


def load_reasoner(params: dict) -> tuple[object, str]:
    """Φ_R from its save_pretrained directory (verified against its manifest) and its identity string.

    Raises:
        StartupError: no checkpoint given.
        CheckpointError: missing, corrupt or mismatched checkpoint (a RuntimeError).
    """
    import torch
    from deder_msgs_py.hashing import sha256_file

    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    if not params["checkpoint"]:
        raise StartupError("parameter 'checkpoint': expected a checkpoint directory")
    torch.set_num_threads(params["torch_threads"])
    policy = ReasoningPolicy.from_pretrained(params["checkpoint"]).to(params["device"])
    digest = sha256_file(Path(params["checkpoint"]) / "manifest.json")[:12]
    return policy, f"{Path(params['checkpoint']).resolve()}@{digest}"


class ReasonerNode(LifecycleNode):
    """Generates the m rationales of one step with a single batched Φ_R call."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("reasoner_node", **kwargs)
        self.params = ros_glue.declare_parameters(self, PARAMETERS)
        self.health = ros_glue.NodeHealth(
            self, "", self.params["diagnostics_period_s"], MutuallyExclusiveCallbackGroup()
        )
        self.configure_error = ""  # why the last configure failed ("" when it did not)
        ros_glue.report_lifecycle(self, self.health, lambda: self.configure_error)
        self.policy = None
        self.pub = None
        self.serving: list = []  # the subscriptions of the active state
        self.slot = LatestSlot()
        self.lane = ros_glue.InferenceLane(self, self.infer, lambda: self.slot.pending())
        self.health.add_source(self.lane.counts)
        if self.params["autostart"]:
            ros_glue.autostart(self)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and verify Φ_R, declare the decoding parameters, create the (inactive) publisher."""
        self.configure_error = ""
        try:
            with ros_glue.CHECKPOINT_LOAD_LOCK:
                self.policy, identity = load_reasoner(self.params)
            ros_glue.declare_once(self, generation_parameters(self.policy), self.params)
        except StartupError as err:  # an empty checkpoint or a bad decoding parameter: already named
            return self._configure_failed(err)
        except (OSError, ValueError, RuntimeError, KeyError, AssertionError) as err:  # CheckpointError is a RuntimeError
            return self._configure_failed(StartupError(f"reasoner checkpoint {self.params['checkpoint']!r}: {err}"))
        except Exception as err:  # noqa: BLE001 - anything else also leaves the node unconfigured, with its reason
            return self._configure_failed(err)
        self.health.checkpoint = identity
        self.pub = self.create_lifecycle_publisher(RationaleSetMsg, RATIONALES_TOPIC,
                                                   ros_glue.qos_profile(RATIONALES_TOPIC))
        ros_glue.log_transition(self, f"configured: {identity} (inactive until activated)")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the publisher, then subscribe to /deder/kg: from here on every KG is served."""
        super().on_activate(state)  # the lifecycle publisher
        before = set(self.subscriptions)
        self.create_subscription(KnowledgeGraphMsg, KG_TOPIC, self.on_kg, ros_glue.qos_profile(KG_TOPIC),
                                 callback_group=self.lane.receipt)
        self.serving = ros_glue.subscriptions_since(self, before)
        self.get_logger().info(f"ready: {self.health.checkpoint}")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop serving: publisher off, subscription gone, the parked KG dropped, inference finished."""
        super().on_deactivate(state)
        self._stop_serving()
        ros_glue.log_transition(self, "deactivated: not serving")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the model and the publisher (back to unconfigured; a configure loads them again)."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop serving and release everything, from whichever state the node was in."""
        super().on_shutdown(state)
        self._stop_serving()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _configure_failed(self, err: BaseException) -> TransitionCallbackReturn:
        self.policy = None
        return ros_glue.transition_failed(self, "configure", err)

    def _stop_serving(self) -> None:
        for sub in self.serving:
            self.destroy_subscription(sub)
        self.serving = []
        if not ros_glue.drain_lane(self.lane, self.slot.take):
            self.get_logger().warning("an inference was still running when serving stopped; its result is dropped")

    def _release(self) -> None:
        if self.pub is not None:
            self.destroy_lifecycle_publisher(self.pub)
        self.pub, self.policy = None, None
        self.slot = LatestSlot()  # a later episode numbering (a restarted kg_node) starts afresh
        self.health.checkpoint = ""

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
        policy, pub = self.policy, self.pub  # a cleanup may drop them; this inference keeps its own
        if policy is None or pub is None:
            return
        try:
            policy.config.max_new_tokens = self.params["max_new_tokens"]
            rationales = policy.generate(kg.task, format_subgraph(kg.triples))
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
        self.health.served(latency_ms)


def main(args: list[str] | None = None) -> None:
    """``ros2 run deder_reasoner_node reasoner_node`` / ``python -m deder_reasoner_node.reasoner_node``."""
    ros_glue.exit_with(ros_glue.run_nodes([ReasonerNode], args if args is not None else sys.argv))


if __name__ == "__main__":
    main()
