"""``InferenceLane``: a model node's inference callback in its own callback group, entered directly by the
receiving thread when idle; ``drain_lane`` stops it serving."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup


class InferenceLane:
    """A node's inference callback in its own mutually exclusive callback group, entered directly.

    The receiving subscription parks its input (in a ``slots.LatestSlot``) and calls :meth:`kick`. When
    the lane's group is idle, the receiving thread enters that group itself, exactly as the executor
    would (``beginning_execution`` / ``ending_execution``), and runs the inference at once. When the group
    is busy, the lane's guard condition is triggered and the executor dispatches the inference as soon as
    the group frees. Either way inference never runs twice at once and always takes the newest input.

    Why: dispatching through the guard condition costs one more executor round per model hop
    (``benchmarks/bench_ros.py``; the figures are in docs/RESULTS.md).
    The receiving subscription belongs in a reentrant group (:attr:`receipt`), so inputs that arrive
    while an inline inference runs are still received, checked, counted and parked.
    """

    def __init__(self, node: Any, callback: Callable[[], None], pending: Callable[[], bool]) -> None:
        self.group = MutuallyExclusiveCallbackGroup()
        self.receipt = ReentrantCallbackGroup()
        self._callback = callback
        self._pending = pending
        self.guard = node.create_guard_condition(callback, self.group)
        self.inline = 0  # inferences started directly by kick()
        self.dispatched = 0  # kicks that found the group busy and left it to the executor
        self.handed = 0  # inferences started by the lane's own thread for a handed-over input
        self._node = node
        self._wake = threading.Event()
        self._worker: threading.Thread | None = None

    def kick(self, handed: bool = False) -> None:
        """Run the inference now if the lane is idle, else have the executor run it when it frees. An input
        ``handed`` over by another node's callback in this process (``local_handoff``) is run by the lane's
        own thread instead (that callback must not run this node's inference itself, and waking a thread
        costs less than a round of the executor's wait set)."""
        if handed:
            if self._worker is None:
                self._worker = threading.Thread(target=self._serve_handed, name="deder-lane", daemon=True)
                self._worker.start()
            self._wake.set()
            return
        if self._enter():
            self.inline += 1
            self._run()

    def _enter(self) -> bool:
        """Enter the lane's group as the executor would; when it is busy, leave the input to the executor."""
        if self.group.beginning_execution(self.guard):
            return True
        self.dispatched += 1
        self.guard.trigger()
        return False

    def _run(self) -> None:
        """The inference inside the entered group, which is then left (and re-armed for an input parked
        while it ran: the executor may have skipped the busy group)."""
        try:
            self._callback()
        finally:
            self.group.ending_execution(self.guard)
            if self._pending():
                self.guard.trigger()

    def _serve_handed(self) -> None:
        """The lane's thread: one inference per wake-up, entering the group exactly as :meth:`kick` does (a
        daemon: it sleeps on its event while nothing is handed over, and ends with the process)."""
        while True:
            self._wake.wait()
            self._wake.clear()
            if not self._enter():
                continue
            self.handed += 1
            try:
                self._run()
            except Exception as err:  # noqa: BLE001 - as the executor does: logged, and the lane goes on
                self._node.get_logger().error(f"inference of a handed-over input raised {type(err).__name__}: {err}")

    def counts(self) -> list[tuple[str, str]]:
        """How inferences were started so far, as /diagnostics key-value pairs (a NodeHealth source)."""
        return [("lane_inline", str(self.inline)), ("lane_dispatched", str(self.dispatched)),
                ("lane_handed", str(self.handed))]


def drain_lane(lane: InferenceLane, take: Callable[[], Any], timeout_s: float = 30.0) -> bool:
    """Stop serving: drop the parked input (``take``) and wait until an inference in flight has ended.

    Called after the receiving subscriptions are gone (deactivate), so nothing new is parked; holds the
    lane's group for an instant once it is free, which is when no inference runs. Returns False when an
    inference was still running after ``timeout_s`` (the caller logs it; its result is not published,
    the lifecycle publishers being off by then).
    """
    take()
    deadline = time.monotonic() + timeout_s
    while not lane.group.beginning_execution(lane.guard):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)  # polls the group's state, bounded by timeout_s
    lane.group.ending_execution(lane.guard)
    take()  # a kick that raced the subscription's destruction
    return True
