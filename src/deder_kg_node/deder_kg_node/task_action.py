"""``/deder/run_task``: one action goal per task, served by kg_node beside the topic interface.

A goal starts an episode (as ``/deder/start_episode`` does: before the goal is accepted, so an observation
sent after acceptance belongs to it). Every plan of that episode comes back as feedback (episode, step,
plan, rationales, from ``/deder/plan_info``). The goal ends, and with it the episode (kg_node takes no
more observations for it), when

- the caller reports the outcome on ``/deder/report_outcome`` (``reported``; succeeded),
- the planner issues ``End`` (``end``; succeeded) or the goal's ``max_steps``-th plan (``max_steps``;
  succeeded) — each after waiting ``outcome_grace_s`` for a report, which a caller that executes the last
  plan usually sends,
- the goal is cancelled (``canceled``), or
- another task starts an episode (``superseded``; aborted).

The result carries every plan issued, the outcome, and the success the caller reported, if it did.
Only the episode bookkeeping lives here; kg_node's graph state stays under kg_node's lock.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from deder_msgs_py.topics import RUN_TASK_ACTION
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup

from deder_interfaces.action import RunTask

POLL_S = 0.1  # how often a waiting goal re-checks for a cancel request (the cancel callback also wakes it)


@dataclass
class GoalRun:
    """What one goal has seen of its episode."""

    episode: int
    max_steps: int
    pending: deque = field(default_factory=deque)  # Plan objects not yet sent as feedback
    plans: list[str] = field(default_factory=list)
    reported: bool | None = None  # the success the caller reported, None before a report


def decide(run: GoalRun, cancel: bool, superseded: bool, last_plan_at: float | None, now: float,
           grace_s: float) -> str | None:
    """The outcome of a goal from what it has seen, or None while it goes on (pure; first rule wins)."""
    if cancel:
        return "canceled"
    if run.reported is not None:
        return "reported"
    if superseded:
        return "superseded"
    if last_plan_at is not None and now - last_plan_at >= grace_s:
        return "end" if run.plans and run.plans[-1] == "End" else "max_steps"
    return None


class TaskActionServer:
    """The RunTask action server on ``node`` (a KgNode: ``lock``, ``episode``, ``begin_episode``,
    ``episode_services.announce_task``, ``end_episode``, ``params``, ``health``)."""

    def __init__(self, node: Any) -> None:
        self.node = node
        self.cond = threading.Condition()
        self.runs: dict[int, GoalRun] = {}
        self._begun: dict[int, tuple[Any, int]] = {}  # id(goal request) -> (request, episode)
        # Reentrant: a running goal waits in its execute callback while others are accepted or cancelled.
        self.server = ActionServer(node, RunTask, RUN_TASK_ACTION, execute_callback=self.execute,
                                   goal_callback=self.on_goal, cancel_callback=self.on_cancel,
                                   callback_group=ReentrantCallbackGroup())

    # Called by kg_node (under its lock) -------------------------------------------------------------
    def on_plan(self, plan: Any) -> None:
        """A plan of the current episode arrived on /deder/plan_info."""
        with self.cond:
            run = self.runs.get(plan.episode)
            if run is not None:
                run.pending.append(plan)
                self.cond.notify_all()

    def on_outcome(self, episode: int, success: bool) -> None:
        """The caller reported how ``episode`` ended."""
        with self.cond:
            run = self.runs.get(episode)
            if run is not None:
                run.reported = success
            self.cond.notify_all()

    def wake(self) -> None:
        """Something every goal must look at happened (a new episode began)."""
        with self.cond:
            self.cond.notify_all()

    # Action callbacks ---------------------------------------------------------------------------------
    def on_goal(self, goal: Any) -> GoalResponse:
        """Start the goal's episode before accepting it; refuse an unusable task."""
        with self.node.lock:
            problem = self.node.begin_episode(goal.task, RUN_TASK_ACTION)
            if problem:
                self.node.get_logger().warning(f"{RUN_TASK_ACTION}: goal refused: {problem}")
                return GoalResponse.REJECT
            episode = self.node.episode
            self.node.episode_services.announce_task(goal.task)
        with self.cond:
            self.runs[episode] = GoalRun(episode, int(goal.max_steps) or int(self.node.params["max_steps"]))
            self._begun[id(goal)] = (goal, episode)
        return GoalResponse.ACCEPT

    def on_cancel(self, _handle: Any) -> CancelResponse:
        """Cancelling is always allowed; the waiting goal notices at once."""
        self.wake()
        return CancelResponse.ACCEPT

    def execute(self, handle: Any) -> Any:
        """Relay the episode's plans as feedback until an outcome is decided; then end the episode."""
        with self.cond:
            _goal, episode = self._begun.pop(id(handle.request))
            run = self.runs[episode]
        grace_s = float(self.node.params["outcome_grace_s"])
        last_plan_at: float | None = None  # when End or the max_steps-th plan was issued
        while True:
            with self.cond:
                self.cond.wait_for(lambda: run.pending or run.reported is not None or handle.is_cancel_requested
                                   or self.node.episode != episode, POLL_S)
                plans, outcome = list(run.pending), None
                run.pending.clear()
            for plan in plans:
                if last_plan_at is not None:
                    break  # nothing after End / the last allowed plan counts
                run.plans.append(plan.plan)
                handle.publish_feedback(RunTask.Feedback(episode=episode, step=plan.step, plan=plan.plan,
                                                         rationales=list(plan.rationales)))
                if plan.plan == "End" or len(run.plans) >= run.max_steps:
                    last_plan_at = time.monotonic()
            with self.cond:
                outcome = decide(run, handle.is_cancel_requested, self.node.episode != episode, last_plan_at,
                                 time.monotonic(), grace_s)
            if outcome is not None:
                break
        with self.node.lock:
            if self.node.episode == episode:
                self.node.end_episode(outcome)
        with self.cond:
            self.runs.pop(episode, None)
        result = RunTask.Result(episode=episode, plans=run.plans, outcome=outcome,
                                success_reported=run.reported is not None, success=bool(run.reported))
        if outcome == "canceled":
            handle.canceled()
        elif outcome == "superseded":
            handle.abort()
        else:
            handle.succeed()
        self.node.health.extra["last_goal"] = f"episode {episode}: {outcome}"
        return result
