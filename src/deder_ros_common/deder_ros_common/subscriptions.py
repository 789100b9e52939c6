"""``/deder/task`` read with both durabilities, each sample handed on once."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

from deder_msgs_py.topics import TASK_TOPIC
from std_msgs.msg import String

from deder_ros_common.qos import qos_profile, volatile


class RecentSamples:
    """The last few samples seen, by (source timestamp, payload): one sample that reaches a node through
    two subscriptions of the same topic (a transient-local and a volatile one) is handled once."""

    def __init__(self, size: int = 16) -> None:
        self._keys: deque = deque(maxlen=size)

    def first_time(self, data: str, info: Any) -> bool:
        """True the first time this sample is seen (the message info's ``source_timestamp`` + its text)."""
        stamp = info.get("source_timestamp") if isinstance(info, dict) else getattr(info, "source_timestamp", None)
        key = (stamp, data)
        if stamp is not None and key in self._keys:
            return False
        self._keys.append(key)
        return True


def subscribe_tasks(node: Any, callback: Callable[[Any], None], group: Any) -> None:
    """Read ``/deder/task`` with both durabilities and hand each sample to ``callback`` once.

    The transient-local reader gets a latched task published before the node started; the volatile one
    matches a default-QoS publisher (``create_publisher(String, '/deder/task', 10)``), which a
    transient-local reader would not. A transient-local publisher reaches both readers; RecentSamples
    drops the second copy.
    """
    recent = RecentSamples()

    def on_sample(msg: Any, info: Any) -> None:
        if recent.first_time(msg.data, info):
            callback(msg)

    qos = qos_profile(TASK_TOPIC)
    for profile in (qos, volatile(qos)):
        node.create_subscription(String, TASK_TOPIC, on_sample, profile, callback_group=group)
