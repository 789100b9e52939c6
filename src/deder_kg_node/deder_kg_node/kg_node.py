"""KgNode: keeps the embodied knowledge graph, applies U on each observation and publishes V's subgraph.

Topics: ``/deder/task`` and ``/deder/observation`` in (``std_msgs/String``), ``/deder/plan_info`` in
(``deder_interfaces/PlanInfo``: a_{t-1}, tagged with its (episode, step) so it is matched to the right step),
``/deder/kg`` out (``deder_interfaces/KnowledgeGraph``), ``/diagnostics`` out.

Ordering rules (``sequencer.StepSequencer``, plain logic): observation t waits for the plan of step t-1
(up to ``plan_timeout_s``), since U(g_{t-1}, a_{t-1}, o_t) needs it and the two come from different
publishers. When several observations are queued, the older ones are stale: U still folds them into
the graph, but only the newest is retrieved and published. The episode services and the ``/deder/run_task``
action (``task_action``) start and end episodes beside ``/deder/task``.
"""

from __future__ import annotations

import functools
import sys
import threading
import time
from dataclasses import replace

from deder_msgs_py.schemas import MAX_TEXT_CHARS, KnowledgeGraph, PayloadError, text_problem
from deder_msgs_py.topics import (
    KG_TOPIC,
    OBSERVATION_TOPIC,
    PLAN_INFO_TOPIC,
    REPORT_OUTCOME_SERVICE,
    START_EPISODE_SERVICE,
    TASK_TOPIC,
)
from deder_ros_common.entry import StartupError, exit_with, run_nodes
from deder_ros_common.health import NodeHealth
from deder_ros_common.parameters import declare_parameters
from deder_ros_common.qos import qos_profile
from deder_ros_common.subscriptions import subscribe_tasks
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import String

from deder_interfaces.msg import KnowledgeGraph as KnowledgeGraphMsg
from deder_interfaces.msg import PlanInfo as PlanInfoMsg
from deder_interfaces.srv import ReportOutcome, StartEpisode
from deder_kg_node.embeddings import make_encoder
from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import KGConfig
from deder_kg_node.node_config import PARAMETERS, load_kg_config, retrieval_parameters
from deder_kg_node.sequencer import Drop, StepSequencer
from deder_kg_node.task_action import TaskActionServer
from deder_kg_node.task_echoes import TaskEchoes
from deder_msgs_py import typed


def locked(method):
    """Run a callback under the node's lock: graph state is also touched by the action's goal threads."""
    @functools.wraps(method)
    def run(self, *args, **kwargs):
        with self.lock:
            return method(self, *args, **kwargs)
    return run


class KgNode(Node):
    """The embodied KG of one episode at a time: U on every observation, V's subgraph per served step."""

    def __init__(self) -> None:
        super().__init__("kg_node")
        self.params = declare_parameters(self, PARAMETERS)
        try:
            self.base_config, identity = load_kg_config(self.params["checkpoint"])
            declare_parameters(self, retrieval_parameters(self.base_config), self.params)
            make_encoder(self.params["encoder"])  # load E(.) now: a missing MiniLM fails start-up, not step 0
        except (OSError, ValueError, TypeError, RuntimeError) as err:
            raise StartupError(f"KG configuration from checkpoint {self.params['checkpoint']!r}: {err}") from err
        inference = MutuallyExclusiveCallbackGroup()  # the topic and service callbacks that touch graph state
        self.lock = threading.RLock()  # ... and the action's goal callbacks, which run in their own group
        self.health = NodeHealth(
            self, identity, self.params["diagnostics_period_s"], MutuallyExclusiveCallbackGroup()
        )
        self.task = ""
        self.graph: EpisodeKG | None = None
        self.steps = StepSequencer(self.params)  # episode and step numbering, a_{t-1} before o_t
        self.pub = self.create_publisher(KnowledgeGraphMsg, KG_TOPIC, qos_profile(KG_TOPIC))
        self.task_pub = self.create_publisher(String, TASK_TOPIC, qos_profile(TASK_TOPIC))
        self._echoes = TaskEchoes()  # tasks announced here, not yet seen coming back
        # The task subscriptions are created first so an executor that finds task and observation ready
        # together serves the task first.
        subscribe_tasks(self, self.on_task, inference)
        self.create_subscription(String, OBSERVATION_TOPIC, self.on_observation,
                                 qos_profile(OBSERVATION_TOPIC), callback_group=inference)
        self.create_subscription(PlanInfoMsg, PLAN_INFO_TOPIC, self.on_plan_info, qos_profile(PLAN_INFO_TOPIC),
                                 callback_group=inference)
        self.create_timer(min(0.1, self.params["plan_timeout_s"] / 4), self.check_timeout, callback_group=inference)
        self.create_service(StartEpisode, START_EPISODE_SERVICE, self.on_start_episode, callback_group=inference)
        self.create_service(ReportOutcome, REPORT_OUTCOME_SERVICE, self.on_report_outcome, callback_group=inference)
        self.tasks = TaskActionServer(self)
        self.get_logger().info(f"ready: {identity}, {self.config()}")

    @property
    def episode(self) -> int:
        """The current episode (-1 before the first task)."""
        return self.steps.episode

    def config(self) -> KGConfig:
        """The KG config in force: the checkpoint's, with V's runtime parameters applied."""
        return replace(self.base_config, delta=float(self.params["delta"]), top_k=self.params["top_k"],
                       encoder=self.params["encoder"])

    @locked
    def on_task(self, msg: String) -> None:
        """A task on /deder/task starts a new episode (unless it is this node's own echo, below)."""
        if self._echoes.is_echo(msg.data, time.monotonic()):
            return
        self.begin_episode(msg.data, TASK_TOPIC)

    def announce_task(self, task: str) -> None:
        """Publish a task that started an episode here (service, action) on /deder/task, so the rest of
        the graph (the planner withdraws its latched plan, recorders log it) sees every episode start
        the same way; the copy that comes back to this node's own task subscription is skipped."""
        self._echoes.announced(task, time.monotonic())
        self.task_pub.publish(String(data=task))

    @locked
    def on_start_episode(self, request: StartEpisode.Request, response: StartEpisode.Response) -> StartEpisode.Response:
        """``/deder/start_episode``: start an episode and answer with its number once it has begun."""
        problem = self.begin_episode(request.task, START_EPISODE_SERVICE)
        response.accepted = problem is None
        response.episode = max(self.episode, 0)
        response.message = problem or ""
        if problem is None:
            self.announce_task(request.task)
        return response

    def begin_episode(self, task: str, source: str) -> str | None:
        """A new task starts a new episode: empty graph, step 0, no previous plan. Returns why the task
        was refused (counted as a rejection on ``source``), or None."""
        problem = text_problem(task, MAX_TEXT_CHARS)
        if problem:
            self.health.reject(source, problem)
            return problem
        self.task = task
        self.graph = EpisodeKG(self.config())
        self.graph.reset(self.task)
        self._count(self.steps.begin())
        self.health.extra["episode"] = str(self.episode)
        self.health.publish()  # an immediate report tells drivers the episode has started
        self.tasks.wake()  # a running goal of the previous episode is superseded
        self.pump()
        return None

    @locked
    def on_report_outcome(self, request: ReportOutcome.Request,
                          response: ReportOutcome.Response) -> ReportOutcome.Response:
        """``/deder/report_outcome``: the caller says how the current episode ended; that ends it."""
        if self.episode < 0 or request.episode != self.episode:
            response.accepted = False
            response.message = f"episode {request.episode} is not the current episode ({self.episode})"
            return response
        self.health.extra["last_outcome"] = f"episode {self.episode}: {'success' if request.success else 'failure'}"
        self.tasks.on_outcome(self.episode, bool(request.success))
        self.end_episode("reported")
        response.accepted = True
        return response

    def end_episode(self, why: str) -> None:
        """No more observations for the current episode: queued ones are dropped, later ones refused."""
        self._count(self.steps.end(why))
        self.health.extra["episode_ended"] = why

    @locked
    def on_observation(self, msg: String) -> None:
        """Number the observation within the episode and queue it for U and V."""
        problem = text_problem(msg.data, MAX_TEXT_CHARS)
        if problem:
            self.health.reject(OBSERVATION_TOPIC, problem)
            return
        self._count(self.steps.add_observation(msg.data, time.time()))
        self.pump()

    @locked
    def on_plan_info(self, msg: PlanInfoMsg) -> None:
        """Remember a_t of the current episode; it is the previous action of step t+1."""
        try:
            plan = typed.from_msg(msg, "plan")
        except PayloadError as err:
            self.health.reject(PLAN_INFO_TOPIC, err.reason)
            return
        drops = self.steps.add_plan(plan.episode, plan.step, plan.plan)
        self._count(drops)
        if not drops:
            self.tasks.on_plan(plan)
            self.pump()

    @locked
    def check_timeout(self) -> None:
        """Give up waiting for a plan that never came (planner down or dropped the step)."""
        drops = self.steps.check_timeout()
        if drops:
            self._count(drops)
            self.pump()

    def _count(self, drops: list[Drop]) -> None:
        for drop in drops:
            self.health.drop(drop.kind, drop.detail)

    def pump(self) -> None:
        """Serve queued observations in order while the previous step's plan is known."""
        while (ready := self.steps.next_ready()) is not None:
            obs, last_action = ready
            started = time.perf_counter()
            # EpisodeKG is the one U-then-V implementation shared with the in-process policy and training.
            self.graph.config = self.config()  # δ / top_k set at run time apply from this step on
            try:
                triples = self.graph.observe(obs.text, last_action)
            except Exception as err:  # noqa: BLE001 - no single observation may take the node down
                self.health.reject(OBSERVATION_TOPIC, f"U/V failed: {type(err).__name__}: {err}")
                continue
            if self.steps.newer_waiting():  # folded into the graph; only the newest is published
                self.health.drop("stale", f"episode {obs.episode} step {obs.step}")
                continue
            latency_ms = (time.perf_counter() - started) * 1000.0
            payload = KnowledgeGraph(
                episode=obs.episode, step=obs.step, triples=[tuple(t) for t in triples], task=self.task,
                total_triples=len(self.graph.kg), stamp=obs.stamp, latency_ms=latency_ms,
                entities=sorted(self.graph.entities()), avoid=sorted(self.graph.futile),
            )
            try:
                out = typed.to_msg(payload)
            except PayloadError as err:  # e.g. an observation naming an object longer than a triple allows
                self.health.reject(OBSERVATION_TOPIC, f"subgraph not encodable: {err.reason}")
                continue
            self.pub.publish(out)
            self.steps.published(obs.step)
            self.health.served(latency_ms)
            self.health.extra["step"] = str(obs.step)


def main(args: list[str] | None = None) -> None:
    """``ros2 run deder_kg_node kg_node`` / ``python -m deder_kg_node.kg_node``."""
    exit_with(run_nodes([KgNode], args if args is not None else sys.argv))


if __name__ == "__main__":
    main()
