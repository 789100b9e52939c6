"""kg_node's episode services: ``/deder/start_episode`` starts an episode and answers once it has begun,
``/deder/report_outcome`` ends the current one; a task started here is announced on ``/deder/task``, and
the copy that comes back to kg_node's own task subscription is recognised (``task_echoes``)."""

from __future__ import annotations

import time
from typing import Any

from deder_msgs_py.topics import REPORT_OUTCOME_SERVICE, START_EPISODE_SERVICE, TASK_TOPIC
from deder_ros_common.qos import qos_profile
from std_msgs.msg import String

from deder_interfaces.srv import ReportOutcome, StartEpisode
from deder_kg_node.task_echoes import TaskEchoes


class EpisodeServices:
    """The two services on ``node`` (a KgNode: ``lock``, ``episode``, ``begin_episode``, ``end_episode``,
    ``tasks``, ``health``), served in ``group``, and the /deder/task announcements."""

    def __init__(self, node: Any, group: Any) -> None:
        self.node = node
        self.task_pub = node.create_publisher(String, TASK_TOPIC, qos_profile(TASK_TOPIC))
        self.echoes = TaskEchoes()  # tasks announced here, not yet seen coming back
        node.create_service(StartEpisode, START_EPISODE_SERVICE, self.on_start_episode, callback_group=group)
        node.create_service(ReportOutcome, REPORT_OUTCOME_SERVICE, self.on_report_outcome, callback_group=group)

    def announce_task(self, task: str) -> None:
        """Publish a task that started an episode here (service, action) on /deder/task, so the rest of
        the graph (the planner withdraws its latched plan, recorders log it) sees every episode start
        the same way."""
        self.echoes.announced(task, time.monotonic())
        self.task_pub.publish(String(data=task))

    def is_echo(self, task: str) -> bool:
        """Whether a task received on /deder/task is this node's own announcement coming back."""
        return self.echoes.is_echo(task, time.monotonic())

    def on_start_episode(self, request: StartEpisode.Request, response: StartEpisode.Response) -> StartEpisode.Response:
        """Start an episode and answer with its number once it has begun."""
        with self.node.lock:
            problem = self.node.begin_episode(request.task, START_EPISODE_SERVICE)
            response.accepted = problem is None
            response.episode = max(self.node.episode, 0)
            response.message = problem or ""
            if problem is None:
                self.announce_task(request.task)
        return response

    def on_report_outcome(self, request: ReportOutcome.Request,
                          response: ReportOutcome.Response) -> ReportOutcome.Response:
        """The caller says how the current episode ended; that ends it. A report for another episode, or for
        one that has already ended (a second report), is refused with the reason and changes nothing."""
        with self.node.lock:
            episode = self.node.episode
            if episode < 0 or request.episode != episode:
                response.accepted = False
                response.message = f"episode {request.episode} is not the current episode ({episode})"
                return response
            if self.node.steps.ended:  # a repeat (or a report after the goal ended it): idempotent, refused
                why = self.node.health.extra.get("episode_ended", "ended")
                last = self.node.health.extra.get("last_outcome", "")
                response.accepted = False
                response.message = (f"episode {episode} has already ended ({why}{': ' + last if last else ''}); "
                                    "this report changes nothing")
                return response
            outcome = "success" if request.success else "failure"
            self.node.health.extra["last_outcome"] = f"episode {episode}: {outcome}"
            self.node.tasks.on_outcome(episode, bool(request.success))
            self.node.end_episode("reported")
            response.accepted = True
        return response
