"""Every service and the action the stack offers, fuzzed from an independent client with random and
boundary requests (wrong episode ids, texts at and past the limits, unknown transitions, goal and cancel
storms): every request is answered, no node exits, and the stack still plans afterwards. Bounded: a fixed
number of requests per service (seeded), each waited for at most a few seconds."""

from __future__ import annotations

import random
import threading
from pathlib import Path

import pytest

from deder_training.ros.bringup import Bringup, stack_overrides
from deder_training.ros.graph_client import StackClient, ros_env, wait_until

pytestmark = [pytest.mark.ros, pytest.mark.slow]
N_REQUESTS = 25  # per service
ANSWER_S = 20.0  # most a single answer may take (a transition that loads nothing answers in milliseconds)


def _answer(future, what: str):
    event = threading.Event()
    future.add_done_callback(lambda _f: event.set())
    assert event.wait(ANSWER_S), f"no answer to {what}"
    return future.result()


def _texts(rng: random.Random) -> list[str]:
    from deder_msgs_py.schemas import MAX_TEXT_CHARS

    return ["", " ", "\x00", "put a pen on desk.", "ü" * 50, "x" * MAX_TEXT_CHARS, "x" * (MAX_TEXT_CHARS + 1),
            "".join(chr(rng.randint(1, 0xD7FF)) for _ in range(rng.randint(1, 300)))]


@pytest.fixture(scope="module")
def stack(tiny_checkpoint: Path, tmp_path_factory: pytest.TempPathFactory):
    domain = random.randint(101, 232)
    up = Bringup(overrides=stack_overrides(tiny_checkpoint), env=ros_env(domain),
                 log_dir=tmp_path_factory.mktemp("fuzz"))
    up.start()
    client = StackClient("test_fuzz_client", domain_id=domain)
    try:
        client.wait_for_stack(90.0)
        yield up, client
    finally:
        client.close()
        codes = up.stop()
    assert all(code == 0 for code in codes.values()), codes


def _still_plans(up, client) -> None:
    from deder_training.sim.env import AlfredEnv
    from deder_training.sim.procgen import generate_tasks

    assert not up.failed(), up.failed()
    task = generate_tasks(1, seed=3)[0]
    episode = client.start_episode(task.description)
    client.publish_observation(AlfredEnv(task).reset())
    assert client.wait_reply(episode, 0, 60.0).plan


def test_episode_services_answer_every_request(stack) -> None:
    from deder_msgs_py.topics import REPORT_OUTCOME_SERVICE, START_EPISODE_SERVICE

    from deder_interfaces.srv import ReportOutcome, StartEpisode

    up, client = stack
    rng = random.Random(0)
    start = client.node.create_client(StartEpisode, START_EPISODE_SERVICE)
    report = client.node.create_client(ReportOutcome, REPORT_OUTCOME_SERVICE)
    wait_until(lambda: start.service_is_ready() and report.service_is_ready(), 30.0, "the episode services")
    texts = _texts(rng)
    for i in range(N_REQUESTS):
        task = texts[i % len(texts)]
        reply = _answer(start.call_async(StartEpisode.Request(task=task)), "start_episode")
        assert reply.accepted or reply.message  # a refusal says why
        if not task.strip() or len(task) > len(texts[5]):
            assert not reply.accepted  # an empty task or one past the limit is refused
        episode = rng.choice([0, reply.episode, reply.episode + 1, 2**64 - 1, rng.randrange(2**64)])
        answer = _answer(report.call_async(ReportOutcome.Request(episode=episode, success=rng.random() < 0.5)),
                         "report_outcome")
        assert answer.accepted or answer.message  # a refusal says why
    _still_plans(up, client)


def test_lifecycle_and_parameter_services_answer_every_request(stack) -> None:
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import GetParameters, SetParameters

    up, client = stack
    rng = random.Random(1)
    values = [ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True),
              ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=-(2**63)),
              ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float("nan")),
              ParameterValue(type=ParameterType.PARAMETER_STRING, string_value="x" * 10_000),
              ParameterValue(type=ParameterType.PARAMETER_NOT_SET)]
    for node in ("reasoner_node", "planner_node"):
        change = client.node.create_client(ChangeState, f"/{node}/change_state")
        state = client.node.create_client(GetState, f"/{node}/get_state")
        offered = client.node.create_client(GetAvailableTransitions, f"/{node}/get_available_transitions")
        wait_until(lambda c=change, s=state, o=offered: c.service_is_ready() and s.service_is_ready()
                   and o.service_is_ready(), 30.0, f"{node}'s lifecycle services")
        for _ in range(N_REQUESTS):  # every transition but the ones that stop serving
            transition = rng.choice([Transition(id=rng.choice([1, 3, 99, 255, 0])), Transition(label="configure"),
                                     Transition(label="activate"), Transition(label="\x00" * 3),
                                     Transition(label="ü" * 200)])
            _answer(change.call_async(ChangeState.Request(transition=transition)), "change_state")
            assert _answer(state.call_async(GetState.Request()), "get_state").current_state.label == "active"
        assert _answer(offered.call_async(GetAvailableTransitions.Request()), "transitions").available_transitions
    for node in ("kg_node", "reasoner_node", "planner_node"):
        setter = client.node.create_client(SetParameters, f"/{node}/set_parameters")
        getter = client.node.create_client(GetParameters, f"/{node}/get_parameters")
        wait_until(lambda s=setter, g=getter: s.service_is_ready() and g.service_is_ready(), 30.0, f"{node} params")
        names = ["checkpoint", "diagnostics_period_s", "constrained", "delta", "max_pending", "no_such", ""]
        for _ in range(N_REQUESTS):
            request = SetParameters.Request(parameters=[Parameter(name=rng.choice(names), value=rng.choice(values))])
            results = _answer(setter.call_async(request), "set_parameters").results
            assert len(results) == 1
        assert _answer(getter.call_async(GetParameters.Request(names=names)), "get_parameters") is not None
    _still_plans(up, client)


def test_the_action_survives_goal_and_cancel_storms(stack) -> None:
    from deder_msgs_py.topics import RUN_TASK_ACTION
    from rclpy.action import ActionClient

    from deder_interfaces.action import RunTask

    up, client = stack
    rng = random.Random(2)
    actions = ActionClient(client.node, RunTask, RUN_TASK_ACTION)
    assert actions.wait_for_server(timeout_sec=30.0)
    texts = _texts(rng)
    handles = []
    for i in range(N_REQUESTS):
        goal = RunTask.Goal(task=texts[i % len(texts)], max_steps=rng.choice([0, 1, 2**32 - 1]))
        handles.append(_answer(actions.send_goal_async(goal), "send_goal"))
    for handle in handles:  # cancel every goal, accepted or not, twice
        if handle.accepted:
            for _ in range(2):
                assert _answer(handle.cancel_goal_async(), "cancel") is not None
    for handle in handles:
        if handle.accepted:
            assert _answer(handle.get_result_async(), "the goal's result") is not None
    _still_plans(up, client)
