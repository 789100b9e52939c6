"""Which inputs a model node serves: the (episode, step) gate and the slot that keeps only the newest
admitted input for the inference callback. Plain logic, no rclpy."""

from __future__ import annotations

import threading
from typing import Any


class StepGate:
    """Admits (episode, step) tags that move forward; anything older is stale or out of order.

    Stale: from an episode before the current one. Out of order: the current episode, but a step at or
    before the last one admitted (a duplicate or a late arrival).
    """

    def __init__(self) -> None:
        self.episode = -1
        self.step = -1

    def check(self, episode: int, step: int) -> str | None:
        """Return None and advance when the tag is new, else ``"stale"`` or ``"out_of_order"``."""
        if episode < self.episode:
            return "stale"
        if episode == self.episode and step <= self.step:
            return "out_of_order"
        self.episode, self.step = episode, step
        return None


class LatestSlot:
    """Holds the newest admitted input for an inference callback; an unserved older one is superseded.

    ``offer`` is called from a subscription callback, ``take`` from the inference callback (another
    thread under the MultiThreadedExecutor), hence the lock.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._gate = StepGate()
        self._item: Any = None

    def offer(self, episode: int, step: int, item: Any) -> str | None:
        """Store ``item``; returns the drop kind when the new item (or the one it replaced) is dropped."""
        with self._lock:
            kind = self._gate.check(episode, step)
            if kind:
                return kind
            replaced = self._item is not None
            self._item = item
            return "stale" if replaced else None

    def take(self) -> Any:
        """The pending item (or None), leaving the slot empty."""
        with self._lock:
            item, self._item = self._item, None
            return item

    def pending(self) -> bool:
        """Whether an item waits to be taken."""
        with self._lock:
            return self._item is not None
