"""PlannerNode: Φ_P on each rationale set: ``/deder/rationales`` in, ``/deder/plan`` (the plan string) and
``/deder/plan_info`` (the tagged ``Plan`` with per-stage latencies) out.

A managed (lifecycle) node like ReasonerNode: configure loads and verifies the checkpoint, activate
subscribes (rationales, KG facts, tasks) and serves, deactivate stops serving and withdraws the latched
plan, cleanup drops the model; ``autostart`` (default true) runs configure and activate at start-up.

Same shape as ReasonerNode: the subscription validates and parks the newest input; Φ_P runs in its own
callback group (``ros_glue.InferenceLane``), so a set superseded before it was served is dropped as stale and counted.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import OrderedDict
from pathlib import Path

from deder_msgs_py.prompts import subgraph_entities
from deder_msgs_py.ros_glue import LatestSlot, ParamSpec, StartupError
from deder_msgs_py.schemas import PayloadError, Plan
from deder_msgs_py.topics import KG_TOPIC, PLAN_INFO_TOPIC, PLAN_TOPIC, RATIONALES_TOPIC
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_msgs.msg import String

from deder_interfaces.msg import KnowledgeGraph as KnowledgeGraphMsg
from deder_interfaces.msg import PlanInfo as PlanInfoMsg
from deder_interfaces.msg import RationaleSet as RationaleSetMsg
from deder_msgs_py import ros_glue, typed

KG_FACTS_CACHE = 64  # steps of KG facts (entity set, avoided plans) kept for Φ_P
KG_WAIT_S = 1.0  # the KG of a step normally arrives long before its rationales; this covers a slow hop
REMATCH_WAIT_S = 2.0  # at a new episode, how long the fresh /deder/plan publisher waits for known readers

PARAMETERS = {  # declared at construction; the checkpoint itself is checked by configure
    "checkpoint": ParamSpec("", lambda v: None if isinstance(v, str) else "expected a checkpoint directory",
                            "PlanningPolicy save_pretrained directory", read_only=True),
    "device": ParamSpec("cpu", ros_glue.device_name, "torch device", read_only=True),
    "torch_threads": ParamSpec(1, ros_glue.positive_int, "intra-op CPU threads for torch", read_only=True),
    "diagnostics_period_s": ParamSpec(1.0, ros_glue.positive_float, "period of /diagnostics reports"),
    "autostart": ParamSpec(True, ros_glue.boolean, "configure and activate at start-up (false: wait for a lifecycle manager)",
                           read_only=True),
}


def generation_parameters(policy: object) -> dict[str, ParamSpec]:
    """Decoding settings, declared after loading so their defaults are the checkpoint's own."""
    return {
        "num_beams": ParamSpec(policy.config.num_beams, ros_glue.positive_int,
                               "beam size of the plan decoder (default: the checkpoint's)"),
        "max_new_tokens": ParamSpec(policy.config.max_new_tokens, ros_glue.positive_int,
                                    "most tokens of one plan string (default: the checkpoint's)"),
        # Off by default, as in DederPolicy; on, plans may only name the objects present in the KG.
        "constrained_decoding": ParamSpec(False, ros_glue.boolean, "restrict decoding to Table A.6 plans over the objects in the KG"),
        "avoid_futile_repeat": ParamSpec(policy.config.avoid_futile_repeat, ros_glue.boolean,
                                         "no-progress guard: skip KnowledgeGraph.avoid's plans, and End unless Φ_R's next action is End"),
    }


def load_planner(params: dict) -> tuple[object, str]:
    """Φ_P from its save_pretrained directory (verified against its manifest) and its identity string.

    Raises:
        StartupError: no checkpoint given.
        CheckpointError: missing, corrupt or mismatched checkpoint (a RuntimeError).
    """
    import torch
    from deder_msgs_py.hashing import sha256_file

    from deder_planner_node.modeling_planner import PlanningPolicy

    if not params["checkpoint"]:
        raise StartupError("parameter 'checkpoint': expected a checkpoint directory")
    torch.set_num_threads(params["torch_threads"])
    policy = PlanningPolicy.from_pretrained(params["checkpoint"]).to(params["device"])
    digest = sha256_file(Path(params["checkpoint"]) / "manifest.json")[:12]
    return policy, f"{Path(params['checkpoint']).resolve()}@{digest}"


class PlannerNode(LifecycleNode):
    """Turns the rationale set of a step into the plan string a_t."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__("planner_node", **kwargs)
        self.params = ros_glue.declare_parameters(self, PARAMETERS)
        self.health = ros_glue.NodeHealth(
            self, "", self.params["diagnostics_period_s"], MutuallyExclusiveCallbackGroup()
        )
        self.configure_error = ""  # why the last configure failed ("" when it did not)
        ros_glue.report_lifecycle(self, self.health, lambda: self.configure_error)
        self.policy = None
        self.plan_pub = self.info_pub = None
        self.serving: list = []  # the subscriptions of the active state
        self._plan_lock = threading.Lock()  # a plan is never published while its publisher is replaced
        self._plan_latched = False  # /deder/plan's publisher holds a plan for late readers
        self._tasks_seen = 0
        self.slot = LatestSlot()
        self.lane = ros_glue.InferenceLane(self, self.infer, lambda: self.slot.pending())
        self.health.add_source(self.lane.counts)
        # Constrained decoding needs the objects of the step's KG and the guard the plans to avoid, which
        # the KG node published before the reasoner even started on it; cached by (episode, step).
        self.kg_facts: OrderedDict[tuple[int, int], tuple[set[str], list[str]]] = OrderedDict()
        self._kg_facts_cond = threading.Condition()
        if self.params["autostart"]:
            ros_glue.autostart(self)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load and verify Φ_P, declare the decoding parameters, create the (inactive) publishers."""
        self.configure_error = ""
        try:
            with ros_glue.CHECKPOINT_LOAD_LOCK:
                self.policy, identity = load_planner(self.params)
            ros_glue.declare_once(self, generation_parameters(self.policy), self.params)
        except StartupError as err:  # an empty checkpoint or a bad decoding parameter: already named
            return self._configure_failed(err)
        except (OSError, ValueError, RuntimeError, KeyError, AssertionError) as err:  # CheckpointError is a RuntimeError
            return self._configure_failed(StartupError(f"planner checkpoint {self.params['checkpoint']!r}: {err}"))
        except Exception as err:  # noqa: BLE001 - anything else also leaves the node unconfigured, with its reason
            return self._configure_failed(err)
        self.health.checkpoint = identity
        self.plan_pub = self.create_lifecycle_publisher(String, PLAN_TOPIC, ros_glue.qos_profile(PLAN_TOPIC))
        self.info_pub = self.create_lifecycle_publisher(PlanInfoMsg, PLAN_INFO_TOPIC, ros_glue.qos_profile(PLAN_INFO_TOPIC))
        ros_glue.log_transition(self, f"configured: {identity} (inactive until activated)")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the publishers, then subscribe to tasks, KG facts and rationales, and serve."""
        super().on_activate(state)  # the lifecycle publishers
        before = set(self.subscriptions)
        ros_glue.subscribe_tasks(self, self.on_task, MutuallyExclusiveCallbackGroup())
        self.create_subscription(RationaleSetMsg, RATIONALES_TOPIC, self.on_rationales, ros_glue.qos_profile(RATIONALES_TOPIC),
                                 callback_group=self.lane.receipt)
        self.create_subscription(KnowledgeGraphMsg, KG_TOPIC, self.on_kg, ros_glue.qos_profile(KG_TOPIC),
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self.serving = ros_glue.subscriptions_since(self, before)
        self.get_logger().info(f"ready: {self.health.checkpoint}")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop serving; a reader that joins while inactive gets no plan of before (withdrawn)."""
        super().on_deactivate(state)
        self._stop_serving()
        self.clear_latched_plan()
        ros_glue.log_transition(self, "deactivated: not serving")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the model, the publishers and the cached KG facts (back to unconfigured)."""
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
        with self._plan_lock:
            for pub in (self.plan_pub, self.info_pub):
                if pub is not None:
                    self.destroy_lifecycle_publisher(pub)
            self.plan_pub = self.info_pub = None
            self._plan_latched = False
        self.policy = None
        self.slot = LatestSlot()  # a later episode numbering (a restarted kg_node) starts afresh
        with self._kg_facts_cond:
            self.kg_facts.clear()
        self.health.checkpoint = ""

    def on_kg(self, msg: KnowledgeGraphMsg) -> None:
        """Remember the entity names a step's plan may use: the whole KG's (``entities``), or, from a
        publisher that does not send them, the subjects and objects of the retrieved triples."""
        try:
            kg = typed.from_msg(msg, "kg")
        except PayloadError:
            return  # the reasoner rejects and counts bad KG payloads; counting twice would mislead
        with self._kg_facts_cond:
            self.kg_facts[(kg.episode, kg.step)] = (set(kg.entities) or subgraph_entities(kg.triples), list(kg.avoid))
            while len(self.kg_facts) > KG_FACTS_CACHE:
                self.kg_facts.popitem(last=False)
            self._kg_facts_cond.notify_all()

    def on_rationales(self, msg: RationaleSetMsg) -> None:
        """Validate a RationaleSet and park it for inference."""
        try:
            rset = typed.from_msg(msg, "rationales")
        except PayloadError as err:
            self.health.reject(RATIONALES_TOPIC, err.reason)
            return
        if not rset.rationales:
            self.health.reject(RATIONALES_TOPIC, "field 'rationales': empty; Φ_P needs the rationale set")
            return
        dropped = self.slot.offer(rset.episode, rset.step, rset)
        if dropped:
            self.health.drop(dropped, f"rationales episode {rset.episode} step {rset.step}")
        self.lane.kick()

    def _step_facts(self, episode: int, step: int) -> tuple[set[str] | None, list[str]]:
        """(entity set for constrained decoding or None, plans the guard avoids) of one step."""
        constrained, guarded = self.params["constrained_decoding"], self.params["avoid_futile_repeat"]
        # The guard only needs to wait once a KG publisher exists: a planner fed rationales alone (no
        # kg_node on the graph) must not stall KG_WAIT_S on every step for facts that never come.
        if not (constrained or (guarded and self.kg_facts)):
            return None, []
        with self._kg_facts_cond:  # the KG callback runs in another group, so waiting here cannot deadlock
            self._kg_facts_cond.wait_for(lambda: (episode, step) in self.kg_facts, KG_WAIT_S)
            facts = self.kg_facts.get((episode, step))
        if facts is None:
            self.health.drop("unconstrained_no_kg" if constrained else "unguarded_no_kg", f"episode {episode} step {step}")
            return None, []
        return (facts[0] if constrained else None), facts[1]

    def infer(self) -> None:
        """Φ_P on the newest parked set; publish the plan string, then its tagged record."""
        rset = self.slot.take()
        if rset is None:
            return
        started = time.perf_counter()
        upstream_ms = sum(rset.latencies_ms.values()) + rset.latency_ms
        waited_ms = max(0.0, (time.time() - rset.stamp) * 1000.0 - upstream_ms) if rset.stamp > 0 else 0.0
        policy = self.policy  # a cleanup may drop it; this inference keeps its own
        if policy is None:
            return
        try:
            policy.config.num_beams = self.params["num_beams"]
            policy.config.max_new_tokens = self.params["max_new_tokens"]
            policy.config.avoid_futile_repeat = self.params["avoid_futile_repeat"]
            allowed, avoid = self._step_facts(rset.episode, rset.step)
            plan = policy.generate(list(rset.rationales), allowed, avoid)
        except Exception as err:  # noqa: BLE001 - no single input may take the node down
            self.health.reject(RATIONALES_TOPIC, f"Φ_P failed: {type(err).__name__}: {err}")
            return
        latency_ms = (time.perf_counter() - started) * 1000.0
        latencies = dict(rset.latencies_ms)
        latencies.update(reasoner=rset.latency_ms, wait_planner=waited_ms, planner=latency_ms)
        info = Plan(episode=rset.episode, step=rset.step, plan=plan, rationales=list(rset.rationales),
                    stamp=rset.stamp, latencies_ms=latencies)
        try:
            info_msg = typed.to_msg(info)
        except PayloadError as err:
            self.health.reject(RATIONALES_TOPIC, f"plan not encodable: {err.reason}")
            return
        with self._plan_lock:  # lifecycle publishers: nothing goes out unless the node is active
            plan_pub, info_pub = self.plan_pub, self.info_pub
            if plan_pub is None or info_pub is None:
                return
            plan_pub.publish(String(data=plan))
            self._plan_latched = plan_pub.is_activated
        info_pub.publish(info_msg)
        self.health.served(latency_ms)

    def on_task(self, msg: String) -> None:
        """A new task starts a new episode: /deder/plan stops offering the last episode's plan."""
        self.clear_latched_plan()
        self._tasks_seen += 1
        self.health.extra["tasks_seen"] = str(self._tasks_seen)
        self.health.publish()  # an immediate report: drivers can tell the old plan is withdrawn

    def clear_latched_plan(self) -> None:
        """/deder/plan is latched (transient-local, depth 1) so a late reader gets the current plan; after
        a new task the old one must not reach a reader that joins before the first new plan. A publisher
        keeps its history until destroyed, so the episode starts on a new one, which first waits (bounded)
        until the readers matched to the old one have matched it, so none of them misses the new plan."""
        with self._plan_lock:
            if not self._plan_latched or self.plan_pub is None:
                return
            readers = self.plan_pub.get_subscription_count()
            active = self.plan_pub.is_activated
            self.destroy_lifecycle_publisher(self.plan_pub)
            self.plan_pub = self.create_lifecycle_publisher(String, PLAN_TOPIC, ros_glue.qos_profile(PLAN_TOPIC))
            if active:  # replaced while serving: the node's activate has run already
                self.plan_pub.on_activate(None)
            self._plan_latched = False
            deadline = time.monotonic() + REMATCH_WAIT_S
            while self.plan_pub.get_subscription_count() < readers and time.monotonic() < deadline:
                time.sleep(0.002)
            matched = self.plan_pub.get_subscription_count()
        if matched < readers:
            self.get_logger().warning(f"/deder/plan: {matched} of {readers} readers matched the new episode's "
                                      f"publisher within {REMATCH_WAIT_S} s; they may miss its first plan")


def main(args: list[str] | None = None) -> None:
    """``ros2 run deder_planner_node planner_node`` / ``python -m deder_planner_node.planner_node``."""
    ros_glue.exit_with(ros_glue.run_nodes([PlannerNode], args if args is not None else sys.argv))


if __name__ == "__main__":
    main()
