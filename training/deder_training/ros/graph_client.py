"""Driving the DeDer graph from ordinary code: a private ROS environment, waits for matched endpoints
with timeouts (never fixed sleeps), and ``StackClient``, which publishes tasks and observations and
collects the stack's tagged plans. Used by the simulator node, ``deder bag play``, the benchmark and tests."""

from __future__ import annotations

import os
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from deder_msgs_py.schemas import PayloadError
from deder_msgs_py.topics import (
    DIAGNOSTICS_TOPIC,
    KG_TOPIC,
    OBSERVATION_TOPIC,
    PLAN_INFO_TOPIC,
    RATIONALES_TOPIC,
    START_EPISODE_SERVICE,
    TASK_TOPIC,
)

from deder_msgs_py import typed


class GraphTimeout(TimeoutError):
    """The graph did not reach the awaited state in time (a node is down, or discovery failed)."""


def ros_env(domain_id: int | None = None, base: dict[str, str] | None = None) -> dict[str, str]:
    """An environment whose ROS traffic stays on this machine, in ``domain_id`` (random when None)."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id if domain_id is not None else random.randint(1, 100))
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def wait_until(predicate: Callable[[], bool], timeout_s: float, what: str, poll_s: float = 0.01) -> None:
    """Poll ``predicate`` until true; the background executor does the spinning.

    Raises:
        GraphTimeout: naming ``what`` after ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise GraphTimeout(f"timed out after {timeout_s:.1f} s waiting for {what}")
        time.sleep(poll_s)


class PrivateNode:
    """An rclpy node in a context of its own, spun by a background thread: how the drivers of the graph
    (StackClient, the lifecycle client, the graph recorder) talk to it without the caller's rclpy state.
    No rclpy signal handlers are installed, so Ctrl-C stays a KeyboardInterrupt for the calling program."""

    def __init__(self, name: str, domain_id: int | None = None) -> None:
        import rclpy
        from deder_ros_common.entry import shutdown_quietly
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        try:
            self.node = rclpy.create_node(name, context=self.context)
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            shutdown_quietly(self.context)
            raise
        self._thread: threading.Thread | None = None

    def spin_in_background(self) -> None:
        """Start the spin thread (once the node's subscriptions and clients exist)."""
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - shutdown races end the spin thread; nothing to report
            pass

    def close(self) -> None:
        """Stop spinning and release the context."""
        from deder_ros_common.entry import shutdown_quietly

        self.executor.shutdown()
        self.node.destroy_node()
        shutdown_quietly(self.context)
        if self._thread is not None:
            self._thread.join(timeout=5)


@dataclass(frozen=True)
class Reply:
    """A plan the stack published, with the time it was received (``time.perf_counter``)."""

    episode: int
    step: int
    plan: str
    received: float
    latencies_ms: dict[str, float]
    rationales: tuple[str, ...] = ()


class StackClient:
    """A node that feeds the stack and records its ``/deder/plan_info`` replies; spins in a thread."""

    def __init__(self, name: str = "deder_client", domain_id: int | None = None) -> None:
        from deder_ros_common.qos import qos_profile
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import String

        from deder_interfaces.msg import PlanInfo
        from deder_interfaces.srv import StartEpisode

        self._String = String
        self._StartEpisode = StartEpisode
        self._private = PrivateNode(name, domain_id)
        self.context, self.node = self._private.context, self._private.node
        self.task_pub = self.node.create_publisher(String, TASK_TOPIC, qos_profile(TASK_TOPIC))
        self.obs_pub = self.node.create_publisher(String, OBSERVATION_TOPIC, qos_profile(OBSERVATION_TOPIC))
        self.replies: list[Reply] = []
        self.diagnostics: dict[str, dict[str, str]] = {}  # node name -> latest key/values
        self.bad_replies = 0
        self._cond = threading.Condition()
        self.plan_sub = self.node.create_subscription(
            PlanInfo, PLAN_INFO_TOPIC, self._on_plan, qos_profile(PLAN_INFO_TOPIC))
        self.start_client = self.node.create_client(StartEpisode, START_EPISODE_SERVICE)
        self.diag_sub = self.node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diag, 50)
        # KnowledgeGraph.task: the goal the stack holds (a skill layer grounds type-level plans with it)
        self.goals: dict[tuple[int, int], str] = {}  # (episode, step) -> KnowledgeGraph.task
        self.kg_sub = self.node.create_subscription(typed.message_class("kg"), KG_TOPIC, self._on_kg,
                                                    qos_profile(KG_TOPIC))
        self._private.spin_in_background()

    def _on_kg(self, msg: Any) -> None:
        with self._cond:
            self.goals[(int(msg.episode), int(msg.step))] = str(msg.task)
            self._cond.notify_all()

    def held_goal(self, episode: int, step: int, timeout_s: float = 1.0) -> str | None:
        """The goal kg_node held at (episode, step) (``KnowledgeGraph.task``), waiting up to ``timeout_s``
        for that step's graph; None if it never came."""
        with self._cond:
            self._cond.wait_for(lambda: (episode, step) in self.goals, timeout_s)
            return self.goals.get((episode, step))

    def _on_plan(self, msg: Any) -> None:
        try:
            plan = typed.from_msg(msg, "plan")
        except PayloadError:
            self.bad_replies += 1
            return
        with self._cond:
            self.replies.append(Reply(plan.episode, plan.step, plan.plan, time.perf_counter(), plan.latencies_ms,
                                      tuple(plan.rationales)))
            self._cond.notify_all()

    def _on_diag(self, msg: Any) -> None:
        with self._cond:
            for status in msg.status:
                if status.name.startswith("deder/"):
                    self.diagnostics[status.name[len("deder/"):]] = {kv.key: kv.value for kv in status.values}
            self._cond.notify_all()

    def wait_for_stack(self, timeout_s: float = 30.0) -> None:
        """Wait until every hop of the graph has both ends and all three nodes report on /diagnostics.

        Raises:
            GraphTimeout: naming the hop or node that never appeared.
        """
        wait_until(lambda: self.task_pub.get_subscription_count() > 0 and self.obs_pub.get_subscription_count() > 0,
                   timeout_s, f"a subscriber on {TASK_TOPIC} and {OBSERVATION_TOPIC} (is kg_node running?)")
        wait_until(lambda: self.plan_sub.get_publisher_count() > 0, timeout_s,
                   f"a publisher on {PLAN_INFO_TOPIC} (is planner_node running?)")
        wait_until(self.start_client.service_is_ready, timeout_s, f"the {START_EPISODE_SERVICE} service (kg_node)")
        # /deder/kg has three readers: the reasoner, the planner (entities for constrained decoding) and
        # this client (the goal the stack holds).
        for topic, readers in ((KG_TOPIC, 3), (RATIONALES_TOPIC, 1)):
            wait_until(lambda t=topic, n=readers: self.node.count_publishers(t) > 0 and self.node.count_subscribers(t) >= n,
                       timeout_s, f"a publisher and {readers} subscriber(s) on {topic}")
        with self._cond:
            names = ("kg_node", "reasoner_node", "planner_node")
            if not self._cond.wait_for(lambda: all(n in self.diagnostics for n in names), timeout_s):
                missing = [n for n in names if n not in self.diagnostics]
                raise GraphTimeout(f"no /diagnostics report from {missing} within {timeout_s:.1f} s")

    def kg_episode(self) -> int:
        """The episode number kg_node last reported on /diagnostics (-1 before any report)."""
        with self._cond:
            return int(self.diagnostics.get("kg_node", {}).get("episode", "-1"))

    def start_episode(self, task: str, timeout_s: float = 10.0) -> int:
        """Start an episode through kg_node's ``/deder/start_episode`` service; returns its number.

        kg_node answers once the episode has begun, so an observation published after the reply
        belongs to it (a task and an observation on two topics could otherwise arrive in either order).

        Raises:
            GraphTimeout: no answer in ``timeout_s``.
            ValueError: kg_node refused the task (its reason).
        """
        wait_until(self.start_client.service_is_ready, timeout_s, f"the {START_EPISODE_SERVICE} service")
        future = self.start_client.call_async(self._StartEpisode.Request(task=task))
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout_s):
            self.start_client.remove_pending_request(future)
            raise GraphTimeout(f"kg_node did not start a new episode within {timeout_s:.1f} s")
        response = future.result()
        if not response.accepted:
            raise ValueError(f"kg_node refused the task: {response.message}")
        return int(response.episode)

    def publish_task(self, task: str) -> None:
        """Publish a task without waiting (timed replay)."""
        self.task_pub.publish(self._String(data=task))

    def publish_observation(self, text: str) -> float:
        """Publish one observation; returns the publish time (``time.perf_counter``)."""
        now = time.perf_counter()
        self.obs_pub.publish(self._String(data=text))
        return now

    def wait_reply(self, episode: int, step: int, timeout_s: float) -> Reply:
        """The stack's plan for (episode, step).

        Raises:
            GraphTimeout: no such plan arrived in time.
        """
        def find() -> Reply | None:
            return next((r for r in reversed(self.replies) if r.episode == episode and r.step == step), None)

        with self._cond:
            if not self._cond.wait_for(lambda: find() is not None, timeout_s):
                raise GraphTimeout(f"no plan for episode {episode} step {step} within {timeout_s:.1f} s")
            return find()  # type: ignore[return-value]

    def wait_diagnostics(self, predicate: Callable[[dict[str, dict[str, str]]], bool], timeout_s: float) -> None:
        """Wait until the collected /diagnostics satisfy ``predicate``."""
        with self._cond:
            if not self._cond.wait_for(lambda: predicate(self.diagnostics), timeout_s):
                raise GraphTimeout(f"diagnostics never satisfied the check; last: {self.diagnostics}")

    def close(self) -> None:
        """Stop spinning and release the private context."""
        self._private.close()
