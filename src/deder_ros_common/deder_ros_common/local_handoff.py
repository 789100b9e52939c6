"""``LocalHandoff``: in the single-process stack, a stage hands its payload to the next stage in the same
process directly, before publishing it. Plain logic, no rclpy.

rclpy has no intra-process transport (rclcpp's ``use_intra_process_comms`` has no Python counterpart): a
message from kg_node to reasoner_node in one process still goes through the DDS writer, the executor's wait
set and a deserialisation, about 1 ms a hop on this machine (docs/RESULTS.md). With the handoff on
(``deder_training.ros.stack`` turns it on; the three-process stack never does), kg_node gives its
``KnowledgeGraph`` to the reasoner and the planner, and the reasoner its ``RationaleSet`` to the planner,
as the schema objects they would have decoded; every payload is still published on its topic for every
other reader (bags, clients, ``ros2 topic echo``). The receiving node serves whichever copy of a step
comes first and drops the other unserved (:meth:`HandedTags.claim`), so nothing is counted twice.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from typing import Any

Receiver = Callable[[Any], None]


class LocalHandoff:
    """Topic -> the receivers in this process; off until :meth:`enable`."""

    def __init__(self) -> None:
        self.enabled = False
        self._lock = threading.Lock()
        self._receivers: dict[str, list[Receiver]] = {}

    def enable(self) -> None:
        """Hand payloads over in this process from now on (the single-process stack, before building its nodes)."""
        self.enabled = True

    def connect(self, topic: str, receiver: Receiver) -> bool:
        """Receive ``topic``'s payloads from this process's publisher; returns whether the handoff is on
        (off: nothing is connected and the node keeps to its subscription)."""
        if not self.enabled:
            return False
        with self._lock:
            self._receivers.setdefault(topic, []).append(receiver)
        return True

    def disconnect(self, receiver: Receiver) -> None:
        """Stop handing anything to ``receiver`` (deactivate)."""
        with self._lock:
            for topic, receivers in self._receivers.items():
                self._receivers[topic] = [r for r in receivers if r != receiver]

    def deliver(self, topic: str, payload: Any) -> int:
        """Hand ``payload`` (a validated schema object) to every receiver of ``topic``; returns how many."""
        if not self.enabled:
            return 0
        with self._lock:
            receivers = list(self._receivers.get(topic, ()))
        for receiver in receivers:
            receiver(payload)
        return len(receivers)


class HandedTags:
    """The (episode, step) tags of one topic a node took lately, by either path: the handoff and the DDS
    copy race (a node may publish before it hands over), and whichever comes first claims the tag."""

    def __init__(self, keep: int = 16) -> None:
        self._lock = threading.Lock()
        self._tags: deque[tuple[int, int]] = deque(maxlen=keep)
        self.count = 0  # payloads taken from the handoff so far

    def claim(self, episode: int, step: int, handed: bool) -> bool:
        """Whether this copy of (episode, step) is the first (serve it); the later one is dropped unserved
        and uncounted."""
        with self._lock:
            if (episode, step) in self._tags:
                return False
            self._tags.append((episode, step))
            self.count += handed
            return True


#: The process's handoff (one per process, as the stack's nodes are).
HANDOFF = LocalHandoff()
