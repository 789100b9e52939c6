"""PlannerNode: Φ_P on each rationale set: ``/deder/rationales`` in, ``/deder/plan`` (the plan string) and
``/deder/plan_info`` (the tagged ``Plan`` with per-stage latencies) out. A managed node shaped like
ReasonerNode (``ManagedPolicyNode``): activate subscribes to rationales, KG facts and tasks; deactivate also
withdraws the latched plan. The newest set is parked and Φ_P runs in its own callback group (a superseded
set is dropped, counted). KG facts: ``kg_facts``; the plan: ``plan_decision``; publishing: ``plan_outputs``."""

from __future__ import annotations

import sys
import time

from deder_msgs_py.schemas import PayloadError, RationaleSet
from deder_msgs_py.topics import KG_TOPIC, RATIONALES_TOPIC
from deder_ros_common.entry import StartupError, exit_with, run_nodes
from deder_ros_common.managed_policy import ManagedPolicyNode
from deder_ros_common.param_spec import ParamSpec
from deder_ros_common.qos import qos_profile
from deder_ros_common.subscriptions import subscribe_tasks
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from std_msgs.msg import String

from deder_interfaces.msg import KnowledgeGraph as KnowledgeGraphMsg
from deder_interfaces.msg import RationaleSet as RationaleSetMsg
from deder_msgs_py import typed
from deder_planner_node.kg_facts import KgFacts
from deder_planner_node.node_parameters import PARAMETERS, decoding_specs
from deder_planner_node.plan_decision import decide_plan
from deder_planner_node.plan_outputs import PlanOutputs
from deder_planner_node.plan_record import plan_record, waited_ms


class PlannerNode(ManagedPolicyNode):
    """Turns the rationale set of a step into the plan string a_t."""

    checkpoint_kind = "planner"

    def __init__(self, **kwargs: object) -> None:
        super().__init__("planner_node", PARAMETERS, **kwargs)
        self.outputs = PlanOutputs(self)
        self.kg_facts = KgFacts()  # the step's objects and avoided plans, published before its rationales
        self.start()

    plan_pub = property(lambda self: self.outputs.plan_pub, doc="/deder/plan's lifecycle publisher (None unconfigured).")

    def policy_class(self) -> type:
        """Φ_P's class (imported at configure: torch and transformers load with the checkpoint)."""
        from deder_planner_node.modeling_planner import PlanningPolicy

        return PlanningPolicy

    def load_policy(self) -> tuple[object, str]:
        """Φ_P from its checkpoint; an End2End baseline (reading observations, not rationales) fails configure."""
        policy, identity = super().load_policy()
        if policy.config.inputs != "rationales":
            raise StartupError(f"{self.params['checkpoint']}: a Φ_P with inputs={policy.config.inputs!r} (the End2End "
                               "baseline) reads no rationale sets; planner_node serves inputs='rationales'")
        return policy, identity

    def decoding_parameters(self, policy: object) -> dict[str, ParamSpec]:
        """Beam width, length, constrained decoding and the no-progress guard (defaults: the checkpoint's)."""
        return decoding_specs(policy.config, self.served)

    def create_outputs(self) -> None:
        """The /deder/plan and /deder/plan_info lifecycle publishers."""
        self.outputs.create()

    def subscribe(self) -> None:
        """Tasks (both durabilities), rationales (the lane's reentrant group) and KG facts."""
        subscribe_tasks(self, self.on_task, MutuallyExclusiveCallbackGroup())
        self.create_subscription(RationaleSetMsg, RATIONALES_TOPIC, self.on_rationales, qos_profile(RATIONALES_TOPIC),
                                 callback_group=self.lane.receipt)
        self.create_subscription(KnowledgeGraphMsg, KG_TOPIC, self.on_kg, qos_profile(KG_TOPIC),
                                 callback_group=MutuallyExclusiveCallbackGroup())
        self.take_handoff(KG_TOPIC, lambda kg, _handed: self.kg_facts.add_kg(kg))  # in one process: both
        self.take_handoff(RATIONALES_TOPIC, self.accept_rationales)  # straight from their nodes

    def withdraw_outputs(self) -> None:
        """A reader that joins while inactive gets no plan of before."""
        self.outputs.withdraw()

    def release_outputs(self) -> None:
        """Destroy the publishers and forget the cached KG facts."""
        self.outputs.destroy()
        self.kg_facts.clear()

    def on_kg(self, msg: KnowledgeGraphMsg) -> None:
        """Remember the entity names a step's plan may use and the plans its guard avoids."""
        if self.handed_copy(KG_TOPIC, msg):
            return
        try:
            self.kg_facts.add_kg(typed.from_msg(msg, "kg"))
        except PayloadError:
            return  # the reasoner rejects and counts bad KG payloads; counting twice would mislead

    def on_rationales(self, msg: RationaleSetMsg) -> None:
        """Validate a RationaleSet and park it for inference (unless the reasoner handed it over already)."""
        if self.handed_copy(RATIONALES_TOPIC, msg):
            return
        try:
            rset = typed.from_msg(msg, "rationales")
        except PayloadError as err:
            self.health.reject(RATIONALES_TOPIC, err.reason)
            return
        self.accept_rationales(rset)

    def accept_rationales(self, rset: RationaleSet, handed: bool = False) -> None:
        """Park a validated set; the lane runs Φ_P on it (on the lane's own thread when it was ``handed`` over)."""
        if not rset.rationales:
            self.health.reject(RATIONALES_TOPIC, "field 'rationales': empty; Φ_P needs the rationale set")
            return
        dropped = self.slot.offer(rset.episode, rset.step, rset)
        if dropped:
            self.health.drop(dropped, f"rationales episode {rset.episode} step {rset.step}")
        self.lane.kick(handed)

    def infer(self) -> None:
        """Φ_P on the newest parked set; publish the plan string, then its tagged record."""
        rset, policy = self.slot.take(), self.policy  # a cleanup may drop the policy; this inference keeps its own
        if rset is None or policy is None:
            return
        started = time.perf_counter()
        wait_ms = waited_ms(rset, time.time())
        try:
            plan = decide_plan(self, policy, rset)
        except Exception as err:  # noqa: BLE001 - no single input may take the node down
            self.health.reject(RATIONALES_TOPIC, f"Φ_P failed: {type(err).__name__}: {err}")
            return
        latency_ms = (time.perf_counter() - started) * 1000.0
        sent, problem = self.outputs.send(plan_record(rset, plan, latency_ms, wait_ms))
        if problem:
            self.health.reject(RATIONALES_TOPIC, problem)
        elif sent:
            self.health.served(latency_ms)

    def on_task(self, msg: String) -> None:
        """A new task starts a new episode: /deder/plan stops offering the last episode's plan."""
        self.outputs.withdraw()
        self.health.extra["tasks_seen"] = str(int(self.health.extra.get("tasks_seen", "0")) + 1)
        self.health.publish()  # an immediate report: drivers can tell the old plan is withdrawn


def main(args: list[str] | None = None) -> None:
    """``ros2 run deder_planner_node planner_node`` / ``python -m deder_planner_node.planner_node``."""
    exit_with(run_nodes([PlannerNode], args if args is not None else sys.argv))


if __name__ == "__main__":
    main()
