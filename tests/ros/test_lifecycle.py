"""reasoner_node and planner_node as managed (lifecycle) nodes, over real processes: transitions happen in
order, a node serves only while active, a bad checkpoint fails configure (the node stays up, unconfigured,
and says why), and ``deder up`` / ``Bringup`` stop with one error line when a configure fails."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from deder_msgs_py.topics import KG_TOPIC, RATIONALES_TOPIC
from ros_harness import NODE_MODULES
from test_packaging import _LAUNCH, STACK_LAUNCH, prefix  # noqa: F401 - the colcon-style install fixture, for the launch test

from deder_training.ros.bringup import Bringup, stack_overrides
from deder_training.ros.graph_client import GraphTimeout, StackClient, wait_until
from deder_training.ros.lifecycle_client import LifecycleClient, LifecycleError

pytestmark = pytest.mark.ros

MANAGED = ("reasoner_node", "planner_node")
INPUT = {"reasoner_node": KG_TOPIC, "planner_node": RATIONALES_TOPIC}


@pytest.fixture
def processes():
    """Start node processes (logs to files); every one is stopped in teardown."""
    started: list[subprocess.Popen] = []

    def start(node: str, params: dict, env: dict, tmp: Path) -> tuple[subprocess.Popen, Path]:
        params_file = tmp / f"{node}.yaml"
        params_file.write_text(yaml.safe_dump({node: {"ros__parameters": params}}))
        log = tmp / f"{node}.log"
        with open(log, "w") as out:
            proc = subprocess.Popen([sys.executable, "-m", NODE_MODULES[node], "--ros-args", "--params-file",
                                     str(params_file)], env=env, stdout=out, stderr=subprocess.STDOUT)
        started.append(proc)
        return proc, log

    yield start
    for proc in started:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in started:
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def subscribed(client: StackClient, node: str) -> set[str]:
    """The topics ``node`` subscribes to, as the graph sees them."""
    return {name for name, _types in client.node.get_subscriber_names_and_types_by_node(node, "/")}


def test_transitions_in_order_and_serving_only_while_active(
        tiny_checkpoint: Path, domain_env: dict, tmp_path: Path, processes) -> None:
    """autostart false: unconfigured and not subscribed; configure -> inactive (checkpoint loaded, still
    not subscribed); activate -> active, and a plan comes back end to end equal to the in-process policy's;
    deactivate -> inactive, unsubscribed, nothing served; the transition events arrive in exactly that order."""
    from deder_training.evaluation.policy_dir import load_policy
    from deder_training.sim.env import AlfredEnv
    from deder_training.sim.procgen import generate_tasks

    domain = int(domain_env["ROS_DOMAIN_ID"])
    processes("kg_node", {"checkpoint": str(tiny_checkpoint)}, domain_env, tmp_path)
    for node in MANAGED:
        processes(node, {"checkpoint": str(tiny_checkpoint / node[:-5]), "autostart": False}, domain_env, tmp_path)
    lc = LifecycleClient("test_lifecycle", domain_id=domain)
    client = StackClient("test_lifecycle_client", domain_id=domain)
    try:
        for node in MANAGED:
            lc.watch(node, 120)  # the process is up: its transition_event publisher has matched
            assert lc.get_state(node, 30) == "unconfigured"
            report = lc.wait_report(node, lambda v: v.get("state") == "unconfigured", 30)
            assert report["checkpoint"] == ""  # nothing loaded yet
            assert INPUT[node] not in subscribed(client, node)

        started = time.monotonic()
        lc.change_states(MANAGED, "configure", 120)
        for node in MANAGED:
            assert lc.get_state(node) == "inactive"
            report = lc.wait_report(node, lambda v: v.get("state") == "inactive", 10, since=started)
            assert report["checkpoint"].startswith(str((tiny_checkpoint / node[:-5]).resolve()) + "@")
            assert INPUT[node] not in subscribed(client, node)  # loaded, still not serving

        for node in ("planner_node", "reasoner_node"):
            assert lc.change_state(node, "activate", 30) == "active"
        client.wait_for_stack(60)  # includes both readers of /deder/kg and the reader of /deder/rationales
        task = generate_tasks(1, seed=5)[0]
        env = AlfredEnv(task, max_steps=6)
        first = env.reset()
        episode = client.start_episode(task.description)
        client.publish_observation(first)
        reply = client.wait_reply(episode, 0, 60)
        reference = load_policy(tiny_checkpoint)
        reference.reset(task.description)
        assert reply.plan == reference.act(first)

        assert lc.change_state("reasoner_node", "deactivate", 30) == "inactive"
        wait_until(lambda: KG_TOPIC not in subscribed(client, "reasoner_node"), 10, "reasoner_node to unsubscribe")
        served = lc.wait_report("reasoner_node", lambda v: True, 10, since=time.monotonic())["served"]
        assert served == "1"  # step 0, counted before the deactivate (reports come from the node's timer)
        client.publish_observation(env.step(reply.plan).observation)
        client.wait_diagnostics(lambda d: d.get("kg_node", {}).get("step") == "1", 30)  # kg_node published step 1
        since = time.monotonic()
        for _ in range(2):  # two full reports after the KG went out: a serving reasoner answers in < 1 s
            report = lc.wait_report("reasoner_node", lambda v: True, 10, since=since)
            since = time.monotonic()
        assert report["served"] == served and report["state"] == "inactive"
        with pytest.raises(GraphTimeout):
            client.wait_reply(episode, 1, 0.1)

        assert lc.wait_events("reasoner_node", 6) == [
            ("unconfigured", "configuring"), ("configuring", "inactive"),
            ("inactive", "activating"), ("activating", "active"),
            ("active", "deactivating"), ("deactivating", "inactive"),
        ]
        assert lc.wait_events("planner_node", 4) == [
            ("unconfigured", "configuring"), ("configuring", "inactive"),
            ("inactive", "activating"), ("activating", "active"),
        ]
        assert len(lc.events("reasoner_node")) == 6 and len(lc.events("planner_node")) == 4
    finally:
        client.close()
        lc.close()


def _corrupt_planner(tiny_checkpoint: Path, root: Path) -> Path:
    broken = root / "planner"
    shutil.copytree(tiny_checkpoint / "planner", broken)
    (broken / "model.safetensors").write_bytes(b"not a safetensors file")
    return broken


@pytest.mark.parametrize(("node", "problem"), [("reasoner_node", "missing"), ("planner_node", "corrupt")])
def test_a_bad_checkpoint_fails_configure_and_the_node_stays_up(
        node: str, problem: str, tiny_checkpoint: Path, domain_env: dict, tmp_path: Path, processes) -> None:
    """ChangeState answers false, the node stays unconfigured and alive (a second try fails the same way),
    its /diagnostics carry the reason, and its log has one line naming it."""
    checkpoint = tmp_path / "nope" if problem == "missing" else _corrupt_planner(tiny_checkpoint, tmp_path)
    expected = "does not exist" if problem == "missing" else "corrupt"
    proc, log = processes(node, {"checkpoint": str(checkpoint), "autostart": False}, domain_env, tmp_path)
    lc = LifecycleClient("test_lifecycle_bad", domain_id=int(domain_env["ROS_DOMAIN_ID"]))
    try:
        lc.watch(node, 120)
        for _attempt in range(2):
            with pytest.raises(LifecycleError) as failure:
                lc.change_state(node, "configure", 60)
            err = failure.value
            assert err.node == node and err.transition == "configure"
            assert f"{node}: configure failed (state 'unconfigured')" in str(err), str(err)
            assert expected in err.reason and str(checkpoint) in err.reason, err.reason
            assert lc.get_state(node) == "unconfigured"
            assert proc.poll() is None, log.read_text()
        report = lc.wait_report(node, lambda v: v.get("state") == "unconfigured" and "configure_error" in v, 10)
        assert expected in report["configure_error"]
        assert lc.wait_events(node, 4) == [("unconfigured", "configuring"), ("configuring", "unconfigured")] * 2
    finally:
        lc.close()
    wait_until(lambda: log.read_text().count("configure failed:") == 2, 10, "the failure in the node's log")
    lines = [line for line in log.read_text().splitlines() if "configure failed:" in line]
    assert all(expected in line and f"[{node}]" in line for line in lines), lines
    assert "Traceback" not in log.read_text()


def test_deder_up_with_a_bad_checkpoint_fails_configure_with_one_line(tiny_checkpoint: Path, tmp_path: Path,
                                                                      domain_env: dict) -> None:
    """Three processes: one ``deder up: error:`` line naming planner_node and its reason, exit 1, every
    child stopped cleanly."""
    policy = tmp_path / "policy"
    shutil.copytree(tiny_checkpoint, policy)
    (policy / "planner" / "model.safetensors").write_bytes(b"not a safetensors file")
    argv = [sys.executable, "-m", "deder_training.cli", "up", "--checkpoint", str(policy), "--log-dir", str(tmp_path / "logs")]
    out = subprocess.run(argv, env=domain_env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 1, out.stdout + out.stderr
    errors = [line for line in out.stderr.splitlines() if line.strip()]
    assert len(errors) == 1 and errors[0].startswith("deder up: error: planner_node: configure failed"), out.stderr
    assert "corrupt" in errors[0] and "model.safetensors" in errors[0], errors[0]
    assert "nodes running" not in out.stdout  # never announced: nothing was activated
    assert "stopped (kg_node=0, reasoner_node=0, planner_node=0)" in out.stdout, out.stdout


def test_single_process_bringup_with_a_missing_checkpoint_raises_naming_the_node(
        tiny_checkpoint: Path, tmp_path: Path, domain_env: dict) -> None:
    """``Bringup(single_process=True)``: the configure failure is a LifecycleError naming reasoner_node and
    its reason, and the stack process is stopped."""
    overrides = stack_overrides(tiny_checkpoint)
    overrides["reasoner_node"]["checkpoint"] = str(tmp_path / "missing")
    up = Bringup(overrides=overrides, single_process=True, env=domain_env, log_dir=tmp_path / "logs")
    with pytest.raises(LifecycleError) as failure:
        with up:
            pass
    assert failure.value.node == "reasoner_node" and "does not exist" in failure.value.reason
    assert str(failure.value).startswith("reasoner_node: configure failed (state 'unconfigured')")
    assert all(proc.poll() is not None for proc in up.procs.values())


def test_configure_after_cleanup_reloads_and_keeps_the_parameters(tiny_checkpoint: Path, domain_env: dict) -> None:
    """In one process: configure, activate, deactivate, cleanup, configure again succeeds (the decoding
    parameters are not declared twice and keep a value set meanwhile); autostart false starts unconfigured."""
    import rclpy
    from deder_planner_node.planner_node import PlannerNode
    from deder_ros_common.lifecycle import lifecycle_state
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(domain_env["ROS_DOMAIN_ID"]),
               args=["--ros-args", "-p", f"checkpoint:={tiny_checkpoint / 'planner'}", "-p", "autostart:=false"])
    node = PlannerNode(context=context)
    try:
        assert lifecycle_state(node) == "unconfigured" and node.policy is None and not node.has_parameter("num_beams")
        ok = TransitionCallbackReturn.SUCCESS
        assert node.trigger_configure() == ok and node.trigger_activate() == ok
        assert len(node.serving) == 4  # /deder/task (two durabilities), /deder/rationales, /deder/kg
        assert node.set_parameters([Parameter("num_beams", value=1)])[0].successful
        assert not node.set_parameters([Parameter("num_beams", value=0)])[0].successful  # still validated
        assert node.trigger_deactivate() == ok and node.serving == []
        assert node.trigger_cleanup() == ok and node.policy is None and node.plan_pub is None
        assert node.trigger_configure() == ok and node.policy is not None
        assert node.params["num_beams"] == 1 and lifecycle_state(node) == "inactive"
    finally:
        node.destroy_node()
        context.try_shutdown()


@pytest.mark.slow
def test_stack_launch_file_shuts_down_when_a_configure_fails(prefix: Path, tiny_checkpoint: Path, tmp_path: Path) -> None:  # noqa: F811
    """Under Jazzy's launch (a ROS install; not on PyPI): the LifecycleNode handlers configure each managed
    node, a corrupt planner checkpoint fails that configure, and launch logs it and shuts the whole stack
    down by itself, every node stopping cleanly."""
    pytest.importorskip("launch_ros", reason="launch_ros comes with a ROS install, not from PyPI")
    import os

    from deder_training.ros.graph_client import ros_env

    policy = tmp_path / "policy"
    shutil.copytree(tiny_checkpoint, policy)
    (policy / "planner" / "model.safetensors").write_bytes(b"not a safetensors file")
    env = ros_env(base=dict(os.environ, AMENT_PREFIX_PATH=os.pathsep.join(
        [str(prefix), os.environ.get("AMENT_PREFIX_PATH", sys.prefix)])))
    launch_file = prefix / STACK_LAUNCH
    out = subprocess.run([sys.executable, "-c", _LAUNCH, str(launch_file), f"checkpoint:={policy}"], env=env,
                         capture_output=True, text=True, timeout=240)  # ends by itself, or this times out
    text = out.stdout + out.stderr
    assert "planner_node failed to configure" in text, text[-3000:]
    assert "configure failed:" in text and "corrupt" in text, text[-3000:]
    for executable in ("kg_node", "reasoner_node", "planner_node"):
        assert any(f"[{executable}-" in line and "process has finished cleanly" in line
                   for line in text.splitlines()), text[-3000:]


def test_an_invalid_transition_is_refused_and_the_nodes_still_plan(
        tiny_checkpoint: Path, domain_env: dict, tmp_path: Path, processes) -> None:
    """An independent client asks both active managed nodes for transitions their state does not offer
    (configure by id, as ros2 lifecycle does; an unknown id; an unknown label): every request is answered
    ``success: false``, the node stays active, and the stack still plans the in-process policy's plan."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    from deder_training.evaluation.policy_dir import load_policy
    from deder_training.sim.env import AlfredEnv
    from deder_training.sim.procgen import generate_tasks

    domain = int(domain_env["ROS_DOMAIN_ID"])
    procs = [processes("kg_node", {"checkpoint": str(tiny_checkpoint)}, domain_env, tmp_path)[0]]
    for node in MANAGED:  # autostart: configured and activated by themselves
        procs.append(processes(node, {"checkpoint": str(tiny_checkpoint / node[:-5])}, domain_env, tmp_path)[0])
    lc = LifecycleClient("test_invalid_transition", domain_id=domain)
    client = StackClient("test_invalid_transition_client", domain_id=domain)
    try:
        client.wait_for_stack(120)
        for node in MANAGED:
            assert lc.get_state(node, 30) == "active"
            for transition in (Transition(id=Transition.TRANSITION_CONFIGURE), Transition(id=99),
                               Transition(label="bogus")):
                deadline = time.monotonic() + 30
                sent = lc._send(node, "change_state", ChangeState.Request(transition=transition), deadline, "x", None)
                assert lc._receive(node, sent, deadline, "x", None).success is False
            assert lc.get_state(node, 10) == "active"
        with pytest.raises(LifecycleError, match="configure failed"):
            lc.change_state("planner_node", "configure", 30)  # the caller's side: one clear error
        assert all(proc.poll() is None for proc in procs)
        task = generate_tasks(1, seed=5)[0]
        first = AlfredEnv(task, max_steps=6).reset()
        episode = client.start_episode(task.description)
        client.publish_observation(first)
        reference = load_policy(tiny_checkpoint)
        reference.reset(task.description)
        assert client.wait_reply(episode, 0, 60).plan == reference.act(first)
    finally:
        client.close()
        lc.close()
    logs = {node: (tmp_path / f"{node}.log").read_text() for node in MANAGED}
    for text in logs.values():
        assert text.count("refused transition '1' in state 'active'") == 1, text[-2000:]
        assert "Traceback" not in text
