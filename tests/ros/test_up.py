"""``deder up`` end to end: the closed loop through ROS prints SR/GC, the single-process bring-up serves
the same plans as the in-process policy (constrained decoding on), and Ctrl-C stops every node cleanly."""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from deder_training.evaluation.policy_dir import load_policy
from deder_training.ros.bag_play import play_lockstep
from deder_training.ros.bag_record import expert_policy, record
from deder_training.ros.bringup import Bringup, stack_overrides
from deder_training.ros.graph_client import StackClient, ros_env

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_up_sim_prints_sr_gc_equal_to_in_process(tiny_checkpoint: Path, tmp_path: Path) -> None:
    from deder_training.evaluation.harness import evaluate
    from deder_training.ros.sim_node import make_tasks

    out = tmp_path / "result.json"
    argv = [sys.executable, "-m", "deder_training.cli", "up", "--checkpoint", str(tiny_checkpoint), "--sim",
            "--tasks", "2", "--seed", "3", "--max-steps", "4", "--out", str(out)]
    proc = subprocess.run(argv, env=ros_env(random.randint(101, 232)), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "SR " in proc.stdout and "GC " in proc.stdout
    assert "kg_node=0" in proc.stdout and "planner_node=0" in proc.stdout  # clean stop
    ros = json.loads(out.read_text())
    reference = load_policy(tiny_checkpoint)
    local = evaluate(lambda task, seed: reference, make_tasks(2, 3), [3], 4)
    assert ros["result"]["sr_mean"] == local.sr_mean and ros["result"]["gc_mean"] == local.gc_mean
    assert [e["steps"] for e in ros["episodes"]] == [e.steps for e in local.episodes]
    assert len(ros["latencies_ms"]) == sum(e.steps for e in local.episodes)


def test_single_process_stack_serves_an_override_as_in_process(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """A node parameter overrides the policy's serving.json (constrained decoding is on there): free
    decoding in the single-process stack gives the plans and rationales of the in-process policy with the
    same override. Its stages hand their payloads over in the process (every step once, none counted as
    dropped), and the topics are still published: this client reads the goal on /deder/kg."""
    from deder_training.sim.procgen import generate_tasks

    domain = random.randint(101, 232)
    overrides = stack_overrides(tiny_checkpoint)
    overrides["planner_node"]["constrained"] = False
    bag, episodes = record(tmp_path / "bag", generate_tasks(2, seed=11), expert_policy, max_steps=4)
    with Bringup(overrides=overrides, single_process=True, env=ros_env(domain), log_dir=tmp_path) as up:
        client = StackClient("test_single", domain_id=domain)
        try:
            client.wait_for_stack(90.0)
            reports = play_lockstep(client, bag, 60.0)
            steps = len(reports)
            client.wait_diagnostics(lambda d: all(int(d.get(n, {}).get("served", 0)) >= steps
                                                  for n in ("reasoner_node", "planner_node")), 30.0)
            diag = {n: dict(client.diagnostics[n]) for n in ("reasoner_node", "planner_node")}
            goals = [client.held_goal(r.stack_episode, r.step) for r in reports]
        finally:
            client.close()
        assert list(up.procs) == ["stack"]
    reference = load_policy(tiny_checkpoint, constrained=False)
    expected, rationales = [], []
    for episode in episodes:
        reference.reset(episode.task)
        for obs in episode.observations:
            expected.append(reference.act(obs))
            rationales.append(tuple(reference.last_step.rationales))
    assert [r.stack_plan for r in reports] == expected
    assert [r.rationales for r in reports] == rationales
    assert all(goals)  # /deder/kg still reaches readers outside the process
    assert int(diag["reasoner_node"]["handed_over"]) == steps  # each step's KG, once
    assert int(diag["planner_node"]["handed_over"]) == 2 * steps  # its KG facts and its rationales
    for name in ("reasoner_node", "planner_node"):
        assert int(diag[name]["lane_handed"]) + int(diag[name]["lane_dispatched"]) >= steps, diag[name]
        assert not any(k.startswith("dropped") and int(v) for k, v in diag[name].items()), diag[name]


@pytest.mark.parametrize(("sig", "twice"), [(signal.SIGINT, False), (signal.SIGTERM, False), (signal.SIGTERM, True)])
def test_ctrl_c_stops_every_node_cleanly(tiny_checkpoint: Path, tmp_path: Path, sig: int, twice: bool) -> None:
    """One signal stops every node with exit 0; a second one during the shutdown (an impatient user, an
    init system repeating SIGTERM) lets the stop finish, with no traceback."""
    argv = [sys.executable, "-m", "deder_training.cli", "up", "--checkpoint", str(tiny_checkpoint),
            "--log-dir", str(tmp_path)]
    proc = subprocess.Popen(argv, env=ros_env(random.randint(101, 232)), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        serving = proc.stdout.readline()  # the one line of what is served comes first
        assert serving.startswith(f"deder up: serving {tiny_checkpoint.resolve()}:"), serving
        first = proc.stdout.readline()
        assert "nodes running" in first, first
        logs = [tmp_path / f"{n}.log" for n in ("kg_node", "reasoner_node", "planner_node")]
        deadline = time.monotonic() + 120
        while not all(p.exists() and "ready" in p.read_text() for p in logs):  # nodes finished starting
            assert time.monotonic() < deadline and proc.poll() is None, "nodes never became ready"
            time.sleep(0.2)
        proc.send_signal(sig)
        seen = ""
        if twice:
            while "deder up: stopping" not in seen:  # the shutdown has begun: signal again inside it
                line = proc.stdout.readline()
                assert line, seen
                seen += line
            proc.send_signal(sig)
        rest, _ = proc.communicate(timeout=60)
        rest = seen + rest
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, rest
    assert "stopped (kg_node=0, reasoner_node=0, planner_node=0)" in rest and "Traceback" not in rest


def test_bag_record_and_play_cli(tiny_checkpoint: Path, tmp_path: Path) -> None:
    env = ros_env(random.randint(101, 232))
    bag = tmp_path / "bag"
    rec = subprocess.run([sys.executable, "-m", "deder_training.cli", "bag", "record", "--out", str(bag),
                          "--tasks", "2", "--max-steps", "3"], env=env, capture_output=True, text=True, timeout=120)
    assert rec.returncode == 0, rec.stderr
    assert "2 episodes" in rec.stdout and (bag / "metadata.yaml").is_file()
    again = subprocess.run([sys.executable, "-m", "deder_training.cli", "bag", "record", "--out", str(bag)],
                           env=env, capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "never overwritten" in again.stderr
    report = tmp_path / "report.json"
    play = subprocess.run([sys.executable, "-m", "deder_training.cli", "bag", "play", str(bag), "--checkpoint",
                           str(tiny_checkpoint), "--out", str(report)], env=env, capture_output=True, text=True,
                          timeout=300)
    assert play.returncode == 0, play.stdout + play.stderr
    rows = json.loads(report.read_text())
    assert rows and all(r["stack_plan"] is not None for r in rows)
    assert f"{len(rows)} steps, {len(rows)} answered" in play.stdout


def test_an_old_layout_is_one_error_naming_the_policy_folder(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """`deder up --checkpoint runs/default` (a pipeline output folder) is refused before any node starts,
    naming the seed's policy folder to give instead; so is a seed folder without its exported policy."""
    import shutil

    run = tmp_path / "runs" / "default"
    for seed in (2, 0):
        shutil.copytree(tiny_checkpoint, run / f"seed{seed}" / "policy")
    env = ros_env(random.randint(101, 232))
    for given, named in ((run, run / "seed0" / "policy"), (run / "seed1", run / "seed1" / "policy")):
        if given.name == "seed1":
            for part in ("reasoner", "planner"):
                shutil.copytree(tiny_checkpoint / part, given / part / "final")
        proc = subprocess.run([sys.executable, "-m", "deder_training.cli", "up", "--checkpoint", str(given)],
                              env=env, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 1 and "Traceback" not in proc.stderr
        assert proc.stderr.startswith("deder up: error: ") and str(named.resolve()) in proc.stderr
        assert "pids" not in proc.stdout  # nothing was started
