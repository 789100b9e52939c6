"""KgNode: keeps the embodied knowledge graph, applies U on each observation and publishes V's subgraph.

Topics: ``/deder/task`` and ``/deder/observation`` in (``std_msgs/String``), ``/deder/plan_info`` in
(``deder_interfaces/PlanInfo``: a_{t-1} tagged with its (episode, step)), ``/deder/kg`` out
(``deder_interfaces/KnowledgeGraph``), ``/diagnostics`` out. The plain logic is elsewhere: the ordering
rules (o_t waits for a_{t-1}; older queued observations are folded in) in ``sequencer``, U and V over the
ready steps in ``step_server``, their publication in ``step_publisher``; ``episode_services`` and the
``/deder/run_task`` action (``task_action``) start and end episodes beside ``/deder/task``. The rules it
applies (``search_memory``, ``translate_goal``, ``seen_goal``) are deder_msgs_py.rule_registry's."""

from __future__ import annotations

import sys
import threading
import time

from deder_msgs_py.schemas import MAX_TEXT_CHARS, PayloadError, text_problem
from deder_msgs_py.topics import KG_TOPIC, OBSERVATION_TOPIC, PLAN_INFO_TOPIC, TASK_TOPIC
from deder_ros_common.entry import exit_with, run_nodes
from deder_ros_common.health import NodeHealth
from deder_ros_common.locking import locked
from deder_ros_common.parameters import declare_parameters
from deder_ros_common.qos import qos_profile
from deder_ros_common.serving_params import effective
from deder_ros_common.subscriptions import subscribe_tasks
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_msgs.msg import String

from deder_interfaces.msg import KnowledgeGraph as KnowledgeGraphMsg
from deder_interfaces.msg import PlanInfo as PlanInfoMsg
from deder_kg_node.episode_services import EpisodeServices
from deder_kg_node.graph import KGConfig
from deder_kg_node.node_config import PARAMETERS, declare_served, runtime_config
from deder_kg_node.sequencer import StepSequencer
from deder_kg_node.step_publisher import count_drops, publish_ready, read_goal
from deder_kg_node.step_server import StepServer
from deder_kg_node.task_action import TaskActionServer
from deder_msgs_py import typed


class KgNode(Node):
    """The embodied KG of one episode at a time: U on every observation, V's subgraph per served step."""

    def __init__(self) -> None:
        super().__init__("kg_node")
        self.params = declare_parameters(self, PARAMETERS)
        self.base_config, identity, serving = declare_served(self, self.params)  # StartupError: exit 1
        inference = MutuallyExclusiveCallbackGroup()  # the topic and service callbacks that touch graph state
        self.lock = threading.RLock()  # ... and the action's goal callbacks, which run in their own group
        self.health = NodeHealth(self, identity, self.params["diagnostics_period_s"], MutuallyExclusiveCallbackGroup())
        self.health.add_source(lambda: [("observations_received", str(self.received)),
                                        ("observations_queued", str(len(self.steps.queue)))])
        self.steps, self.received = StepSequencer(self.params), 0  # numbering, a_{t-1} before o_t; observations
        self.server = StepServer(self.steps, self.params["checkpoint"], self.params["goal_reader"])  # task, graph, U, V
        self.pub = self.create_publisher(KnowledgeGraphMsg, KG_TOPIC, qos_profile(KG_TOPIC))
        # The task subscriptions are created first so an executor that finds task and observation ready
        # together serves the task first.
        subscribe_tasks(self, self.on_task, inference)
        self.create_subscription(String, OBSERVATION_TOPIC, self.on_observation,
                                 qos_profile(OBSERVATION_TOPIC), callback_group=inference)
        self.create_subscription(PlanInfoMsg, PLAN_INFO_TOPIC, self.on_plan_info, qos_profile(PLAN_INFO_TOPIC),
                                 callback_group=inference)
        self.create_timer(min(0.1, self.params["plan_timeout_s"] / 4), self.check_timeout, callback_group=inference)
        self.episode_services = EpisodeServices(self, inference)  # /deder/start_episode, /deder/report_outcome
        self.tasks = TaskActionServer(self)
        self.get_logger().info(f"ready: {identity}, {self.config()}")  # the first line, then what it serves
        self.get_logger().info(serving)

    episode = property(lambda self: self.steps.episode, doc="The current episode (-1 before the first task).")

    def config(self) -> KGConfig:
        """The KG config in force: the checkpoint's, with V's runtime parameters applied."""
        return runtime_config(self.base_config, self.params)

    @locked
    def on_task(self, msg: String) -> None:
        """A task on /deder/task starts a new episode (unless it is this node's own announcement)."""
        if not self.episode_services.is_echo(msg.data):
            self.begin_episode(msg.data, TASK_TOPIC)

    def begin_episode(self, task: str, source: str) -> str | None:
        """A new task starts a new episode: empty graph, step 0, no previous plan. Returns why the task
        was refused (counted as a rejection on ``source``), or None."""
        problem = text_problem(task, MAX_TEXT_CHARS)
        if problem:
            self.health.reject(source, problem)
            return problem
        s = effective("kg_node", self.params)
        self.health.extra.pop("goal", None), self.health.extra.pop("goal_reading", None)  # the last episode's
        self._count(self.server.begin(task, self.config(), s["search_memory"], s["seen_goal"],
                                      s["goal_reader"] if s["translate_goal"] else "rules"))
        self.health.extra["episode"] = str(self.episode)
        if self.server.reader_problem:  # a goal_reader parameter naming no reader: the word rules read it
            self.health.reject("goal_reader", self.server.reader_problem)
        read_goal(self, self.server.task if self.server.reading is not None else None)  # the learned reader's
        self.health.publish()  # an immediate report tells drivers the episode has started
        self.tasks.wake()  # a running goal of the previous episode is superseded
        return self.pump()  # None

    def end_episode(self, why: str) -> None:
        """No more observations for the current episode: queued ones are dropped, later ones refused."""
        self._count(self.steps.end(why))
        self.health.extra["episode_ended"] = why

    @locked
    def on_observation(self, msg: String) -> None:
        """Number the observation within the episode and queue it for U and V (every one counted)."""
        self.received += 1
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
            read_goal(self, self.server.first_plan(plan.rationales, effective("kg_node", self.params)["translate_goal"]))
            self.tasks.on_plan(plan)
            self.pump()

    @locked
    def check_timeout(self) -> None:
        """Give up waiting for a plan that never came (planner down or dropped the step)."""
        drops = self.steps.check_timeout()
        self._count(drops)
        if drops:
            self.pump()

    _count = count_drops  # each dropped message on /diagnostics under its reason
    pump = publish_ready  # serve the queued observations in order while the previous step's plan is known


def main(args: list[str] | None = None) -> None:
    """``ros2 run deder_kg_node kg_node`` / ``python -m deder_kg_node.kg_node``."""
    exit_with(run_nodes([KgNode], args if args is not None else sys.argv))


if __name__ == "__main__":
    main()
