"""planner_node's outputs: the ``/deder/plan`` and ``/deder/plan_info`` lifecycle publishers, and the latching
of ``/deder/plan`` within an episode (withdrawn when a new one starts)."""

from __future__ import annotations

import threading
import time
from typing import Any

from deder_msgs_py.schemas import PayloadError, Plan
from deder_msgs_py.topics import PLAN_INFO_TOPIC, PLAN_TOPIC
from deder_ros_common.qos import qos_profile
from std_msgs.msg import String

from deder_interfaces.msg import PlanInfo as PlanInfoMsg
from deder_msgs_py import typed

REMATCH_WAIT_S = 2.0  # at a new episode, how long the fresh /deder/plan publisher waits for known readers


class PlanOutputs:
    """The two publishers of a configured planner_node (None otherwise)."""

    def __init__(self, node: Any) -> None:
        self._node = node
        self._lock = threading.Lock()  # a plan is never published while its publisher is replaced
        self._latched = False  # /deder/plan's publisher holds a plan for late readers
        self.plan_pub: Any = None
        self.info_pub: Any = None

    def create(self) -> None:
        """Create both lifecycle publishers (off until the node activates)."""
        self.plan_pub = self._node.create_lifecycle_publisher(String, PLAN_TOPIC, qos_profile(PLAN_TOPIC))
        self.info_pub = self._node.create_lifecycle_publisher(PlanInfoMsg, PLAN_INFO_TOPIC, qos_profile(PLAN_INFO_TOPIC))

    def publish(self, plan: str, info: PlanInfoMsg) -> bool:
        """The plan string, then its tagged record; False (nothing sent) once the publishers are gone.
        Lifecycle publishers: nothing goes out unless the node is active."""
        with self._lock:
            plan_pub, info_pub = self.plan_pub, self.info_pub
            if plan_pub is None or info_pub is None:
                return False
            plan_pub.publish(String(data=plan))
            self._latched = plan_pub.is_activated
        info_pub.publish(info)
        return True

    def send(self, record: Plan) -> tuple[bool, str]:
        """Publish the plan string and its tagged ``record``: (sent, why not) — ``(False, reason)`` for a
        record no typed message can carry, ``(False, "")`` once the publishers are gone."""
        try:
            info = typed.to_msg(record)
        except PayloadError as err:
            return False, f"plan not encodable: {err.reason}"
        return self.publish(record.plan, info), ""

    def withdraw(self) -> None:
        """Stop offering the latched plan.

        /deder/plan is latched (transient-local, depth 1) so a late reader gets the current plan; after a
        new task the old one must not reach a reader that joins before the first new plan. A publisher
        keeps its history until destroyed, so the episode starts on a new one, which first waits (bounded)
        until the readers matched to the old one have matched it, so none of them misses the new plan.
        """
        node = self._node
        with self._lock:
            if not self._latched or self.plan_pub is None:
                return
            readers = self.plan_pub.get_subscription_count()
            active = self.plan_pub.is_activated
            node.destroy_lifecycle_publisher(self.plan_pub)
            self.plan_pub = node.create_lifecycle_publisher(String, PLAN_TOPIC, qos_profile(PLAN_TOPIC))
            if active:  # replaced while serving: the node's activate has run already
                self.plan_pub.on_activate(None)
            self._latched = False
            deadline = time.monotonic() + REMATCH_WAIT_S
            while self.plan_pub.get_subscription_count() < readers and time.monotonic() < deadline:
                time.sleep(0.002)
            matched = self.plan_pub.get_subscription_count()
        if matched < readers:
            node.get_logger().warning(f"/deder/plan: {matched} of {readers} readers matched the new episode's "
                                      f"publisher within {REMATCH_WAIT_S} s; they may miss its first plan")

    def destroy(self) -> None:
        """Destroy both publishers (cleanup, shutdown)."""
        with self._lock:
            for pub in (self.plan_pub, self.info_pub):
                if pub is not None:
                    self._node.destroy_lifecycle_publisher(pub)
            self.plan_pub = self.info_pub = None
            self._latched = False
