"""Graph tests with real processes: the three nodes on a private localhost domain reproduce the in-process
DederPolicy exactly (bag replay and closed loop), and reject malformed input while they keep serving."""

from __future__ import annotations

import random
import time
from pathlib import Path

import pytest
from deder_msgs_py.schemas import PayloadError

from deder_training.evaluation.policy_dir import load_policy
from deder_training.ros.bag_play import play_lockstep
from deder_training.ros.bag_record import expert_policy, record
from deder_training.ros.bringup import Bringup, stack_overrides
from deder_training.ros.graph_client import StackClient, ros_env, wait_until

pytestmark = [pytest.mark.ros, pytest.mark.slow]
MAX_STEPS = 6


@pytest.fixture(scope="module")
def domain() -> int:
    return random.randint(101, 232)


@pytest.fixture(scope="module")
def stack(tiny_checkpoint: Path, domain: int, tmp_path_factory: pytest.TempPathFactory):
    """kg_node, reasoner_node and planner_node as three processes; always stopped at teardown."""
    scratch = tmp_path_factory.mktemp("stack")
    up = Bringup(overrides=stack_overrides(tiny_checkpoint), env=ros_env(domain), log_dir=scratch)
    up.start()
    client = StackClient("test_client", domain_id=domain)
    try:
        client.wait_for_stack(90.0)
        yield up, client
    finally:
        client.close()
        codes = up.stop()
    assert all(code == 0 for code in codes.values()), codes  # SIGINT gives a clean exit


@pytest.fixture(scope="module")
def tasks():
    from deder_training.sim.procgen import generate_tasks

    return generate_tasks(3, seed=5)


@pytest.fixture(scope="module")
def reference(tiny_checkpoint: Path):
    """The in-process policy over the same checkpoint (what the nodes must reproduce)."""
    import torch

    torch.set_num_threads(1)
    return load_policy(tiny_checkpoint)


def test_bag_replay_publishes_the_in_process_plan_for_every_step(stack, tasks, reference, tmp_path: Path) -> None:
    _, client = stack
    bag, episodes = record(tmp_path / "bag", tasks, expert_policy, max_steps=MAX_STEPS)
    reports = play_lockstep(client, bag, step_timeout_s=60.0)
    assert len(reports) == sum(len(e.observations) for e in episodes) > 0
    expected, rationales, subgraphs = [], [], set()
    for episode in episodes:
        reference.reset(episode.task)
        for obs in episode.observations:
            expected.append(reference.act(obs))
            rationales.append(tuple(reference.last_step.rationales))
            subgraphs.add(reference.last_step.subgraph)
    assert len(subgraphs) > 1 and len(set(rationales)) > 1, "the inputs should differ from step to step"
    assert [r.stack_plan for r in reports] == expected
    assert [r.rationales for r in reports] == rationales


def test_closed_loop_sr_matches_in_process_evaluation(stack, tasks, reference) -> None:
    from deder_training.evaluation.harness import evaluate
    from deder_training.ros.sim_node import RosPolicy

    _, client = stack
    ros_policy = RosPolicy(client, step_timeout_s=60.0)
    plans: dict[str, list[str]] = {"ros": [], "in_process": []}

    class Recording:
        """Wraps a policy to keep its plans (the episode loop is evaluate's own)."""

        def __init__(self, inner, key: str) -> None:
            self.inner, self.key = inner, key

        def reset(self, task: str) -> None:
            self.inner.reset(task)

        def act(self, observation: str) -> str:
            plan = self.inner.act(observation)
            plans[self.key].append(plan)
            return plan

    ros = evaluate(lambda task, seed: Recording(ros_policy, "ros"), tasks, [0], MAX_STEPS)
    local = evaluate(lambda task, seed: Recording(reference, "in_process"), tasks, [0], MAX_STEPS)
    assert plans["ros"] == plans["in_process"] and plans["ros"]
    assert (ros.sr_mean, ros.gc_mean) == (local.sr_mean, local.gc_mean)
    assert [(e.won, e.gc, e.steps) for e in ros.episodes] == [(e.won, e.gc, e.steps) for e in local.episodes]


def _bad_typed_messages(rng: random.Random) -> dict[str, list]:
    """Typed messages that ROS delivers but the schemas refuse: per topic, one of each kind of fault."""
    from deder_msgs_py.topics import KG_TOPIC, PLAN_INFO_TOPIC, RATIONALES_TOPIC

    from deder_interfaces.msg import KnowledgeGraph, PlanInfo, RationaleSet, StageLatency, Triple

    def noise(n: int) -> str:
        return "".join(chr(rng.randint(1, 0x2FF)) for _ in range(n))

    nan = float("nan")
    twice = [StageLatency(stage="kg", ms=1.0), StageLatency(stage="kg", ms=2.0)]
    return {
        KG_TOPIC: [KnowledgeGraph(episode=0, step=0, task=""),  # Φ_R needs the task
                   KnowledgeGraph(episode=2**60, step=0, task="t"),  # beyond 2**53
                   KnowledgeGraph(episode=0, step=0, task="t", latency_ms=nan),
                   KnowledgeGraph(episode=0, step=0, task="t" * 5000),
                   KnowledgeGraph(episode=0, step=0, task="t", triples=[Triple(subject="s" * 600, relation="r", object="o")])]
        + [KnowledgeGraph(episode=0, step=0, task=noise(5000))],
        RATIONALES_TOPIC: [RationaleSet(episode=0, step=0, task="t"),  # no rationales
                           RationaleSet(episode=0, step=2**60, task="t", rationales=["r"]),
                           RationaleSet(episode=0, step=0, task="t", rationales=["r"], upstream_latencies=twice),
                           RationaleSet(episode=0, step=0, task="t", rationales=["r"], latency_ms=-1.0)]
        + [RationaleSet(episode=0, step=0, task="t", rationales=[noise(5000)])],
        PLAN_INFO_TOPIC: [PlanInfo(episode=0, step=0, plan="x" * 5000),
                          PlanInfo(episode=2**60, step=0, plan="End"),
                          PlanInfo(episode=0, step=0, plan="End", latencies=twice)],
    }


def test_malformed_input_is_rejected_and_counted_while_serving(stack, tasks) -> None:
    """Typed messages carry well-formed fields by construction; what they cannot rule out (texts over the
    limits, NaN or negative latencies, counts past 2**53, a stage named twice, an empty task or rationale
    set) is refused by the schemas' checks, counted per topic, and the stack keeps serving."""
    from deder_msgs_py.topics import KG_TOPIC, PLAN_INFO_TOPIC, RATIONALES_TOPIC
    from deder_ros_common.qos import qos_profile
    from std_msgs.msg import String

    from deder_msgs_py import typed

    _, client = stack
    bad = _bad_typed_messages(random.Random(0))
    pubs = {t: client.node.create_publisher(type(bad[t][0]), t, qos_profile(t))
            for t in (KG_TOPIC, RATIONALES_TOPIC, PLAN_INFO_TOPIC)}

    wait_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 20.0, "node subscriptions")
    client.task_pub.publish(String(data="   "))  # empty task
    client.obs_pub.publish(String(data=""))  # empty observation
    pubs[PLAN_INFO_TOPIC].publish(bad[PLAN_INFO_TOPIC][0])
    pubs[KG_TOPIC].publish(bad[KG_TOPIC][1])
    pubs[RATIONALES_TOPIC].publish(bad[RATIONALES_TOPIC][1])

    def counted(diag: dict) -> bool:
        kg, rs, pl = (diag.get(n, {}) for n in ("kg_node", "reasoner_node", "planner_node"))
        return (kg.get("rejected[/deder/task]") == "1" and kg.get("rejected[/deder/observation]") == "1"
                and kg.get("rejected[/deder/plan_info]") == "1" and rs.get("rejected[/deder/kg]") == "1"
                and pl.get("rejected[/deder/rationales]") == "1")

    client.wait_diagnostics(counted, 15.0)
    # Still serving: a fresh episode gets its plan.
    from deder_training.sim.env import AlfredEnv

    episode = client.start_episode(tasks[0].description)
    client.publish_observation(AlfredEnv(tasks[0]).reset())
    assert client.wait_reply(episode, 0, 60.0).plan is not None
    # Every kind of fault on every typed input (DDS may coalesce some of them: depth 1), then still serving.
    for topic, messages in bad.items():
        for index, msg in enumerate(messages):
            if index > 0 or topic == PLAN_INFO_TOPIC:  # the first KG / set is refused by the node, not the schema
                with pytest.raises(PayloadError):
                    typed.from_msg(msg)
            pubs[topic].publish(msg)
    before = {n: int(client.diagnostics[n]["rejected"]) for n in ("reasoner_node", "planner_node")}
    client.wait_diagnostics(lambda d: all(int(d[n]["rejected"]) > before[n] for n in before), 15.0)
    episode = client.start_episode(tasks[1].description)
    client.publish_observation(AlfredEnv(tasks[1]).reset())
    assert client.wait_reply(episode, 0, 60.0).plan is not None
    # Every inference was started by the lane, inline or via the executor; the counts reach /diagnostics.
    client.wait_diagnostics(lambda d: all(int(d[n]["served"]) >= 2 for n in before), 15.0)
    for name in before:
        diag = client.diagnostics[name]
        assert int(diag["lane_inline"]) + int(diag["lane_dispatched"]) >= int(diag["served"]) >= 2
    assert not stack[0].failed()


def test_timed_replay_keeps_the_recorded_pace(stack, tasks, reference, tmp_path: Path) -> None:
    """At the recorded timing (slower than the stack plans here) every step is answered, identically."""
    from deder_training.ros.bag_play import play_timed

    _, client = stack
    bag, episodes = record(tmp_path / "bag", tasks[:2], expert_policy, max_steps=3, period_s=1.0)
    start = time.perf_counter()
    reports = play_timed(client, bag, rate=2.0, tail_timeout_s=30.0)
    elapsed = time.perf_counter() - start
    steps = sum(len(e.observations) for e in episodes)
    assert elapsed >= 0.5 * (steps - 1) * 0.9  # paced by the bag (period 1 s at rate 2), not as fast as possible
    expected = []
    for episode in episodes:
        reference.reset(episode.task)
        expected += [reference.act(obs) for obs in episode.observations]
    assert [r.stack_plan for r in reports] == expected


def test_observations_faster_than_planning_fold_into_the_graph(stack, tasks) -> None:
    """A burst of observations: the newest is planned, the backlog is folded in and counted as folded."""
    from deder_training.sim.env import AlfredEnv

    _, client = stack
    env = AlfredEnv(tasks[2])
    texts = [env.reset()] + [env.step(p).observation for p in env.admissible_plans()[:6]]
    episode = client.start_episode(tasks[2].description)
    client.publish_observation(texts[0])
    client.wait_reply(episode, 0, 60.0)
    stale = int(client.diagnostics["kg_node"].get("dropped[folded]", "0"))
    for text in texts[1:]:
        client.publish_observation(text)  # back to back: far faster than one plan
    last = len(texts) - 1
    client.wait_reply(episode, last, 60.0)
    answered = {r.step for r in client.replies if r.episode == episode}
    assert last in answered and len(answered) < len(texts)
    folded = len(texts) - len(answered)
    client.wait_diagnostics(lambda d: int(d["kg_node"].get("dropped[folded]", "0")) >= stale + folded, 15.0)


def test_parameters_are_validated_at_run_time(stack) -> None:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter


    _, client = stack
    srv = client.node.create_client(SetParameters, "/planner_node/set_parameters")
    wait_until(srv.service_is_ready, 20.0, "planner_node's parameter service")

    def set_param(name: str, value) -> object:
        future = srv.call_async(SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()]))
        wait_until(future.done, 20.0, f"the answer to setting {name}")
        return future.result().results[0]

    bad = set_param("num_beams", 0)
    assert not bad.successful and "expected an integer >= 1" in bad.reason
    assert not set_param("checkpoint", "/elsewhere").successful  # read-only
    assert set_param("num_beams", 3).successful  # the checkpoint's own value: later tests are unaffected


def test_a_default_qos_task_publisher_starts_an_episode_and_a_latched_one_starts_one_only(stack, tasks) -> None:
    """rclpy's plain `create_publisher(String, '/deder/task', 10)` is volatile: kg_node now matches it and
    serves its episode; the client's transient-local publisher reaches both of kg_node's task readers,
    and its task still starts exactly one episode."""
    from std_msgs.msg import String

    from deder_training.sim.env import AlfredEnv

    _, client = stack
    plain = client.node.create_publisher(String, "/deder/task", 10)
    try:
        wait_until(lambda: plain.get_subscription_count() > 0, 20.0, "kg_node matching a volatile task publisher")
        env = AlfredEnv(tasks[0], max_steps=MAX_STEPS)
        first = env.reset()
        before = client.kg_episode()
        plain.publish(String(data=tasks[0].description))
        wait_until(lambda: client.kg_episode() == before + 1, 20.0, "the episode of the volatile task")
        client.publish_observation(first)
        reply = client.wait_reply(before + 1, 0, 60.0)
        assert reply.plan
    finally:
        client.node.destroy_publisher(plain)
    latched = client.start_episode(tasks[1].description)
    client.publish_observation(AlfredEnv(tasks[1], max_steps=MAX_STEPS).reset())
    assert client.wait_reply(latched, 0, 60.0).plan and client.kg_episode() == latched == before + 2


def test_a_late_plan_reader_never_gets_the_previous_episodes_plan(stack, tasks) -> None:
    """/deder/plan is latched: a reader joining mid-episode gets the current plan, but one joining after
    a new task and before its first plan gets nothing until that plan, and the reader that was there all
    along misses none of them."""
    from deder_ros_common.qos import qos_profile
    from rclpy.qos import QoSProfile
    from std_msgs.msg import String

    from deder_training.sim.env import AlfredEnv

    _, client = stack
    qos: QoSProfile = qos_profile("/deder/plan")
    got: dict[str, list[str]] = {"early": [], "mid": [], "late": []}
    subs = {name: None for name in got}

    def reader(name: str):
        return client.node.create_subscription(String, "/deder/plan", lambda m: got[name].append(m.data), qos)

    try:
        subs["early"] = reader("early")
        wait_until(lambda: subs["early"].get_publisher_count() > 0, 20.0, "the early reader matching the planner")
        first = client.start_episode(tasks[0].description)
        client.publish_observation(AlfredEnv(tasks[0], max_steps=MAX_STEPS).reset())
        plan_a = client.wait_reply(first, 0, 60.0).plan
        # (the early reader may also hold the last plan of the module's previous test, from before A)
        wait_until(lambda: got["early"][-1:] == [plan_a], 20.0, "the early reader getting episode A's plan")
        early = len(got["early"])
        subs["mid"] = reader("mid")  # mid-episode: the latched plan arrives at once
        wait_until(lambda: got["mid"] == [plan_a], 20.0, "a mid-episode reader getting the current plan")

        seen = int(client.diagnostics.get("planner_node", {}).get("tasks_seen", "0"))
        second = client.start_episode(tasks[1].description)
        client.wait_diagnostics(lambda d: int(d.get("planner_node", {}).get("tasks_seen", "0")) > seen, 20.0)
        subs["late"] = reader("late")
        wait_until(lambda: subs["late"].get_publisher_count() > 0, 20.0, "the late reader matching the planner")
        client.publish_observation(AlfredEnv(tasks[1], max_steps=MAX_STEPS).reset())
        plan_b = client.wait_reply(second, 0, 60.0).plan
        wait_until(lambda: len(got["early"]) > early and got["late"], 20.0, "episode B's plan at both readers")
        assert got["early"][early - 1:] == [plan_a, plan_b]
        assert got["late"] == [plan_b]  # the plan of episode A was never offered to it
    finally:
        for sub in subs.values():
            if sub is not None:
                client.node.destroy_subscription(sub)


def test_out_of_order_and_stale_inputs_are_dropped_and_counted(stack) -> None:
    """Runs last in this module: it moves the reasoner's (episode, step) gate far ahead."""
    from deder_msgs_py.schemas import KnowledgeGraph
    from deder_msgs_py.topics import KG_TOPIC
    from deder_msgs_py.typed import to_msg
    from deder_ros_common.qos import qos_profile

    from deder_interfaces.msg import KnowledgeGraph as KnowledgeGraphMsg

    _, client = stack
    pub = client.node.create_publisher(KnowledgeGraphMsg, KG_TOPIC, qos_profile(KG_TOPIC))

    wait_until(lambda: pub.get_subscription_count() > 0, 20.0, "reasoner subscription")
    kg = dict(triples=[("Agent", "At", "Fridge")], task="put a apple in fridge.")

    def count(key: str) -> int:
        return int(client.diagnostics["reasoner_node"][key])

    # One at a time: /deder/kg keeps depth 1, so a burst could be coalesced by DDS before the node sees it.
    pub.publish(to_msg(KnowledgeGraph(episode=1000, step=5, **kg)))
    client.wait_reply(1000, 5, 30.0)  # served end to end: the planner answered it
    late = count("dropped_out_of_order")
    pub.publish(to_msg(KnowledgeGraph(episode=1000, step=3, **kg)))  # out of order
    client.wait_diagnostics(lambda d: int(d["reasoner_node"]["dropped_out_of_order"]) == late + 1, 15.0)
    stale = count("dropped_stale")
    pub.publish(to_msg(KnowledgeGraph(episode=999, step=9, **kg)))  # an older episode
    client.wait_diagnostics(lambda d: int(d["reasoner_node"]["dropped_stale"]) == stale + 1, 15.0)
    assert not [r for r in client.replies if (r.episode, r.step) in ((1000, 3), (999, 9))]  # never served



