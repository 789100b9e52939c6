"""The tasks kg_node announced on ``/deder/task`` itself (episodes started by a service or the action),
so the copy that comes back to its own task subscription does not start a second episode. Plain logic."""

from __future__ import annotations

from collections import deque

ECHO_WINDOW_S = 5.0  # an announced task that has not come back by then never will


class TaskEchoes:
    """Announced tasks, in order, not yet seen coming back."""

    def __init__(self, window_s: float = ECHO_WINDOW_S) -> None:
        self.window_s = window_s
        self._pending: deque[tuple[str, float]] = deque()  # (task, when announced)

    def announced(self, task: str, now: float) -> None:
        """``task`` was just published by this node."""
        self._pending.append((task, now))

    def is_echo(self, task: str, now: float) -> bool:
        """Whether a task received at ``now`` is one of this node's announcements coming back: the oldest
        pending one with its text, which is forgotten together with every older one (``/deder/task`` keeps
        only the last message, so a reader misses announcements published in a burst; the ones before the
        echo never come back). Announcements older than the window are dropped first."""
        while self._pending and now - self._pending[0][1] > self.window_s:
            self._pending.popleft()
        for index, (announced, _when) in enumerate(self._pending):
            if announced == task:
                for _ in range(index + 1):
                    self._pending.popleft()
                return True
        return False
