"""``/deder/run_task`` and the episode services over real processes: a whole simulated episode through
the action (feedback per step, the caller's reported outcome in the result), cancelling, a goal ended by
``max_steps`` and one superseded by another task."""

from __future__ import annotations

import queue
import random
import threading
from pathlib import Path

import pytest

from deder_training.evaluation.policy_dir import load_policy
from deder_training.ros.bringup import Bringup, stack_overrides
from deder_training.ros.graph_client import StackClient, ros_env, wait_until

pytestmark = [pytest.mark.ros, pytest.mark.slow]
MAX_STEPS = 5


@pytest.fixture(scope="module")
def stack(tiny_checkpoint: Path, tmp_path_factory: pytest.TempPathFactory):
    """The three nodes as processes, a client, and an action client on the client's node."""
    from deder_msgs_py.topics import REPORT_OUTCOME_SERVICE, RUN_TASK_ACTION
    from rclpy.action import ActionClient

    from deder_interfaces.action import RunTask
    from deder_interfaces.srv import ReportOutcome

    domain = random.randint(101, 232)
    scratch = tmp_path_factory.mktemp("action")
    overrides = stack_overrides(tiny_checkpoint)
    overrides["kg_node"]["outcome_grace_s"] = 0.5
    up = Bringup(overrides=overrides, env=ros_env(domain), log_dir=scratch)
    up.start()
    client = StackClient("test_action_client", domain_id=domain)
    try:
        client.wait_for_stack(90.0)
        client.actions = ActionClient(client.node, RunTask, RUN_TASK_ACTION)
        client.outcomes = client.node.create_client(ReportOutcome, REPORT_OUTCOME_SERVICE)
        assert client.actions.wait_for_server(timeout_sec=30.0)
        wait_until(client.outcomes.service_is_ready, 30.0, REPORT_OUTCOME_SERVICE)
        yield client
    finally:
        client.close()
        codes = up.stop()
    assert all(code == 0 for code in codes.values()), codes


@pytest.fixture(scope="module")
def tasks():
    from deder_training.sim.procgen import generate_tasks

    return generate_tasks(3, seed=7)


def done(future, timeout_s: float, what: str):
    """Wait for an rclpy future that the client's spin thread completes."""
    event = threading.Event()
    future.add_done_callback(lambda _f: event.set())
    if not event.wait(timeout_s):
        raise TimeoutError(f"timed out after {timeout_s} s waiting for {what}")
    return future.result()


def send(client, task: str, max_steps: int = 0):
    """Send a RunTask goal; returns (goal handle, feedback queue)."""
    from deder_interfaces.action import RunTask

    feedback: queue.Queue = queue.Queue()
    handle = done(client.actions.send_goal_async(RunTask.Goal(task=task, max_steps=max_steps),
                                                 feedback_callback=lambda m: feedback.put(m.feedback)),
                  30.0, "the goal response")
    return handle, feedback


def kg_dropped(client, kind: str) -> int:
    return int(client.diagnostics.get("kg_node", {}).get(f"dropped[{kind}]", "0"))


def test_a_whole_episode_runs_through_the_action_with_feedback_per_step(stack, tasks, tiny_checkpoint) -> None:
    from action_msgs.msg import GoalStatus

    from deder_interfaces.srv import ReportOutcome
    from deder_training.sim.env import AlfredEnv

    client, task = stack, tasks[0]
    env = AlfredEnv(task, max_steps=MAX_STEPS)
    observation = env.reset()
    handle, feedback = send(client, task.description)
    assert handle.accepted
    observations, steps = [observation], []
    client.publish_observation(observation)  # the episode began before the goal was accepted
    while True:
        step = feedback.get(timeout=60.0)
        steps.append(step)
        result = env.step(step.plan)
        if result.done:
            break
        observations.append(result.observation)
        client.publish_observation(result.observation)
    report = done(client.outcomes.call_async(ReportOutcome.Request(episode=step.episode, success=bool(result.won))),
                  30.0, "the outcome report")
    assert report.accepted
    outcome = done(handle.get_result_async(), 30.0, "the goal's result")
    assert outcome.status == GoalStatus.STATUS_SUCCEEDED
    assert outcome.result.outcome == "reported" and outcome.result.success_reported
    assert outcome.result.success == bool(result.won)
    # One feedback per step, in order, with the plan the in-process policy gives for the same observations.
    assert [s.step for s in steps] == list(range(len(observations)))
    assert {s.episode for s in steps} == {outcome.result.episode}
    assert list(outcome.result.plans) == [s.plan for s in steps]
    reference = load_policy(tiny_checkpoint)
    reference.reset(task.description)
    expected = []
    for obs in observations:
        expected.append(reference.act(obs))
        assert list(steps[len(expected) - 1].rationales) == list(reference.last_step.rationales)
    assert [s.plan for s in steps] == expected
    # The episode is over: a further observation is refused and counted, and never planned for.
    ended = kg_dropped(client, "episode_ended")
    client.publish_observation(observations[-1])
    client.wait_diagnostics(lambda d: int(d["kg_node"].get("dropped[episode_ended]", "0")) > ended, 15.0)
    stale = done(client.outcomes.call_async(ReportOutcome.Request(episode=step.episode + 5, success=True)),
                 30.0, "a report for an unknown episode")
    assert not stale.accepted and "not the current episode" in stale.message
    # A second report for the ended episode is refused, says why, and changes nothing (idempotent).
    again = done(client.outcomes.call_async(ReportOutcome.Request(episode=step.episode, success=not result.won)),
                 30.0, "a second outcome report")
    assert not again.accepted and "has already ended (reported" in again.message
    assert "changes nothing" in again.message and ("success" if result.won else "failure") in again.message


def test_cancelling_a_goal_ends_its_episode(stack, tasks) -> None:
    from action_msgs.msg import GoalStatus

    from deder_training.sim.env import AlfredEnv

    client, task = stack, tasks[1]
    env = AlfredEnv(task, max_steps=20)
    handle, feedback = send(client, task.description)
    client.publish_observation(env.reset())
    first = feedback.get(timeout=60.0)
    client.publish_observation(env.step(first.plan).observation)
    second = feedback.get(timeout=60.0)
    assert (first.step, second.step) == (0, 1)
    cancel = done(handle.cancel_goal_async(), 30.0, "the cancel response")
    assert len(cancel.goals_canceling) == 1
    outcome = done(handle.get_result_async(), 30.0, "the cancelled goal's result")
    assert outcome.status == GoalStatus.STATUS_CANCELED
    assert outcome.result.outcome == "canceled" and list(outcome.result.plans) == [first.plan, second.plan]
    assert not outcome.result.success_reported
    ended = kg_dropped(client, "episode_ended")
    client.publish_observation(env.step(second.plan).observation)
    client.wait_diagnostics(lambda d: int(d["kg_node"].get("dropped[episode_ended]", "0")) > ended, 15.0)
    assert not [r for r in client.replies if r.episode == first.episode and r.step == 2]
    # The stack serves the next episode as usual.
    episode = client.start_episode(tasks[2].description)
    assert episode == first.episode + 1
    client.publish_observation(AlfredEnv(tasks[2]).reset())
    assert client.wait_reply(episode, 0, 60.0).plan


def test_a_goal_ends_at_max_steps_and_another_task_supersedes_a_running_goal(stack, tasks) -> None:
    from action_msgs.msg import GoalStatus

    from deder_training.sim.env import AlfredEnv

    client = stack
    env = AlfredEnv(tasks[0], max_steps=20)
    handle, feedback = send(client, tasks[0].description, max_steps=2)
    client.publish_observation(env.reset())
    first = feedback.get(timeout=60.0)
    client.publish_observation(env.step(first.plan).observation)
    second = feedback.get(timeout=60.0)
    outcome = done(handle.get_result_async(), 30.0, "the result of a goal at max_steps")
    assert outcome.status == GoalStatus.STATUS_SUCCEEDED
    assert outcome.result.outcome in ("max_steps", "end") and len(outcome.result.plans) == 2
    assert list(outcome.result.plans) == [first.plan, second.plan] and not outcome.result.success_reported

    handle, feedback = send(client, tasks[1].description)
    client.publish_observation(AlfredEnv(tasks[1]).reset())
    running = feedback.get(timeout=60.0)
    newer = client.start_episode(tasks[2].description)  # a task from elsewhere takes over the stack
    assert newer == running.episode + 1
    outcome = done(handle.get_result_async(), 30.0, "the superseded goal's result")
    assert outcome.status == GoalStatus.STATUS_ABORTED and outcome.result.outcome == "superseded"
    assert list(outcome.result.plans) == [running.plan]

    refused, _ = send(client, "   ")
    assert not refused.accepted  # an empty task is refused before anything starts
