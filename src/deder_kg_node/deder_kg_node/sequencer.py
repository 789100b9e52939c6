"""kg_node's step sequencer, as plain logic (no rclpy): numbers observations within episodes and hands
them out in order, each only once the plan of the step before it is known.

Why: U(g_{t-1}, a_{t-1}, o_t) needs a_{t-1}, and the plan and the next observation come from different
publishers, so o_t may arrive first; it then waits for a_{t-1} (up to the plan timeout). Observations that
arrive before any task belong to the first episode; an observation left from an earlier episode when a
new task starts is stale. Every decision to drop something is returned as a :class:`Drop`, which the node
counts on ``/diagnostics``.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Observation:
    """o_t with its tag; ``episode`` and ``step`` are -1 for one that came before any task."""

    episode: int
    step: int
    text: str
    stamp: float  # wall-clock arrival, carried to the plan


@dataclass(frozen=True)
class Drop:
    """Something not served: ``kind`` is the /diagnostics counter (stale, overflow, plan_timeout, ...)."""

    kind: str
    detail: str


class StepSequencer:
    """The episode/step bookkeeping of kg_node: one episode at a time.

    ``params`` is read at each use (``max_pending``, ``plan_timeout_s``), so the node's live parameter dict
    applies a value set at run time from the next observation on.
    """

    def __init__(self, params: Mapping[str, Any], clock: Callable[[], float] = time.monotonic) -> None:
        self.params = params
        self.clock = clock
        self.episode = -1
        self.ended = False  # no more observations for this episode (outcome reported, goal ended)
        self.next_step = 0
        self.queue: deque[Observation] = deque()
        self.plans: dict[int, str] = {}  # step -> plan of the current episode
        self.awaiting: tuple[int, float] | None = None  # (published step, when)

    def begin(self) -> list[Drop]:
        """Start the next episode: step 0, no plans; observations from before any task join it."""
        self.episode += 1
        self.ended = False
        self.next_step = 0
        self.plans.clear()
        self.awaiting = None
        leftovers = [o for o in self.queue if o.episode < 0]
        drops = [Drop("stale", f"episode {o.episode} step {o.step}") for o in self.queue if o.episode >= 0]
        self.queue.clear()
        for obs in leftovers:
            drops += self.add_observation(obs.text, obs.stamp)
        return drops

    def end(self, why: str) -> list[Drop]:
        """End the current episode: queued observations are dropped, later ones refused."""
        if self.ended:
            return []
        self.ended = True
        drops = [Drop("episode_ended", f"episode {o.episode} step {o.step} ({why})") for o in self.queue]
        self.queue.clear()
        self.awaiting = None
        return drops

    def add_observation(self, text: str, stamp: float) -> list[Drop]:
        """Number an observation within the episode and queue it (the oldest goes when the queue is full)."""
        if self.ended:
            return [Drop("episode_ended", f"an observation after episode {self.episode} ended")]
        drops = []
        if len(self.queue) >= self.params["max_pending"]:
            old = self.queue.popleft()
            drops.append(Drop("overflow", f"episode {old.episode} step {old.step}"))
        step = self.next_step if self.episode >= 0 else -1
        if self.episode >= 0:
            self.next_step += 1
        self.queue.append(Observation(self.episode, step, text, stamp))
        return drops

    def add_plan(self, episode: int, step: int, plan: str) -> list[Drop]:
        """Remember a_t of the current episode (the previous action of step t+1)."""
        if episode != self.episode:
            return [Drop("stale_plan", f"plan of episode {episode}")]
        self.plans[step] = plan
        return []

    def check_timeout(self) -> list[Drop]:
        """Stop waiting for a plan that never came (planner down, or it dropped the step)."""
        if self.awaiting and self.clock() - self.awaiting[1] > self.params["plan_timeout_s"]:
            step, self.awaiting = self.awaiting[0], None
            return [Drop("plan_timeout", f"step {step}")]
        return []

    def next_ready(self) -> tuple[Observation, str | None] | None:
        """The next observation to serve with its a_{t-1} (None at step 0), taken off the queue; None
        while there is none, or while the plan of the last published step is still awaited."""
        if not self.queue or self.queue[0].episode < 0:
            return None
        if self.awaiting and self.awaiting[0] not in self.plans:
            return None  # o_t must see a_{t-1}
        obs = self.queue.popleft()
        self.awaiting = None
        return obs, (self.plans.get(obs.step - 1) if obs.step > 0 else None)

    def newer_waiting(self) -> bool:
        """A newer observation is queued: the one just folded into the graph need not be published."""
        return bool(self.queue)

    def published(self, step: int) -> None:
        """The subgraph of ``step`` went out: the next observation waits for its plan."""
        self.awaiting = (step, self.clock())
