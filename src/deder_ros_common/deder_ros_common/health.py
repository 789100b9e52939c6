"""A node's health on ``/diagnostics``: traffic counts (served, rejected per topic, dropped per kind), the
last latency and the checkpoint identity, published as ``diagnostic_msgs/DiagnosticArray``."""

from __future__ import annotations

import re
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any

from deder_msgs_py.schemas import NodeStatus
from deder_msgs_py.topics import DIAGNOSTICS_TOPIC
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from deder_ros_common.qos import qos_profile

MAX_LOGGED_REASONS = 32  # distinct rejection reasons logged per node before going quiet


def reason_kind(reason: str) -> str:
    """The kind of a rejection reason: its numbers masked, so JSON errors that differ only in the position
    they name (``line 1 column 5 (char 4)``) or sizes that differ only in the count are one kind."""
    return re.sub(r"\d+", "#", reason)


class NodeHealth:
    """Counts a node's traffic and publishes it as ``diagnostic_msgs/DiagnosticArray`` on /diagnostics.

    The plain-data form is ``deder_msgs_py.schemas.NodeStatus``; this class only counts and converts.
    """

    def __init__(self, node: Any, checkpoint: str, period_s: float, callback_group: Any = None) -> None:
        self._node = node
        self.checkpoint = checkpoint  # checkpoint identity: path and manifest hash
        self.served_count = 0
        self.rejected = Counter()  # per topic
        self.dropped = Counter()  # "stale" / "out_of_order" / node-specific kinds
        self.last_latency_ms = 0.0
        self.extra: dict[str, str] = {}  # node-specific values (episode, step, ...)
        self._sources: list[Callable[[], list[tuple[str, str]]]] = []  # read at each report
        self._labellers: list[Callable[[DiagnosticStatus], None]] = []  # applied to each report
        self._logged: set[str] = set()
        self._rejected_at_last_publish = 0
        self._lock = threading.Lock()  # callbacks of several groups count concurrently
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, qos_profile(DIAGNOSTICS_TOPIC))
        self._timer = node.create_timer(period_s, self.publish, callback_group=callback_group)

    def add_source(self, source: Callable[[], list[tuple[str, str]]]) -> None:
        """Report the (key, value) pairs ``source()`` returns with every status, such as lane counts."""
        self._sources.append(source)

    def add_labeller(self, labeller: Callable[[DiagnosticStatus], None]) -> None:
        """Let ``labeller(status)`` change each report's level and message just before it is published
        (a lifecycle node names its state there)."""
        self._labellers.append(labeller)

    def reject(self, topic: str, reason: str) -> None:
        """Count a malformed payload; log each kind of reason once (``reason_kind``) so a bad publisher
        cannot flood the log, however many positions its broken JSON names."""
        key = f"{topic}: {reason_kind(reason)}"
        with self._lock:
            self.rejected[topic] += 1
            first = key not in self._logged and len(self._logged) < MAX_LOGGED_REASONS
            self._logged.add(key)
        if first:
            self._node.get_logger().warning(f"rejected a message on {topic}: {reason} (logged once)")

    def drop(self, kind: str, detail: str = "") -> None:
        """Count a message dropped as ``stale``, ``out_of_order`` or another named kind."""
        with self._lock:
            self.dropped[kind] += 1
        self._node.get_logger().debug(f"dropped {kind} message {detail}")

    def served(self, latency_ms: float) -> None:
        """Count one answered input and remember how long it took."""
        with self._lock:
            self.served_count += 1
            self.last_latency_ms = latency_ms

    def status(self) -> NodeStatus:
        """The current counts as a ``NodeStatus``."""
        with self._lock:
            values = [("dropped_stale", str(self.dropped["stale"])),
                      ("dropped_out_of_order", str(self.dropped["out_of_order"]))]
            values += [(f"dropped[{k}]", str(n)) for k, n in sorted(self.dropped.items())]
            values += [(f"rejected[{k}]", str(n)) for k, n in sorted(self.rejected.items())]
            values += sorted(self.extra.items())
            for source in self._sources:
                values += source()
            return NodeStatus(
                node=self._node.get_name(), served=self.served_count, rejected=sum(self.rejected.values()),
                dropped=sum(self.dropped.values()), last_latency_ms=self.last_latency_ms,
                checkpoint=self.checkpoint, values=values,
            )

    def publish(self) -> None:
        """Publish one DiagnosticStatus for this node; WARN while rejections keep arriving."""
        st = self.status()
        fresh = st.rejected - self._rejected_at_last_publish
        self._rejected_at_last_publish = st.rejected
        status = DiagnosticStatus()
        status.name = f"deder/{st.node}"
        status.hardware_id = st.checkpoint or "none"
        status.level = DiagnosticStatus.WARN if fresh else DiagnosticStatus.OK
        status.message = f"{fresh} rejected since last report" if fresh else "serving"
        pairs = [("served", str(st.served)), ("rejected", str(st.rejected)), ("dropped", str(st.dropped)),
                 ("last_latency_ms", f"{st.last_latency_ms:.3f}"), ("checkpoint", st.checkpoint)] + st.values
        status.values = [KeyValue(key=k, value=v) for k, v in pairs]
        array = DiagnosticArray()
        array.header.stamp = self._node.get_clock().now().to_msg()
        for labeller in self._labellers:
            labeller(status)
        array.status = [status]
        self._pub.publish(array)
