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


def test_single_process_stack_with_constrained_decoding(tiny_checkpoint: Path, tmp_path: Path) -> None:
    from deder_training.sim.procgen import generate_tasks

    domain = random.randint(101, 232)
    overrides = stack_overrides(tiny_checkpoint, tmp_path)
    overrides["planner_node"]["constrained_decoding"] = True
    bag, episodes = record(tmp_path / "bag", generate_tasks(2, seed=11), expert_policy, max_steps=4)
    with Bringup(overrides=overrides, single_process=True, env=ros_env(domain), log_dir=tmp_path) as up:
        client = StackClient("test_single", domain_id=domain)
        try:
            client.wait_for_stack(90.0)
            reports = play_lockstep(client, bag, 60.0)
        finally:
            client.close()
        assert list(up.procs) == ["stack"]
    reference = load_policy(tiny_checkpoint, constrained=True)
    expected = []
    for episode in episodes:
        reference.reset(episode.task)
        expected += [reference.act(obs) for obs in episode.observations]
    assert [r.stack_plan for r in reports] == expected


@pytest.mark.parametrize(("sig", "twice"), [(signal.SIGINT, False), (signal.SIGTERM, False), (signal.SIGTERM, True)])
def test_ctrl_c_stops_every_node_cleanly(tiny_checkpoint: Path, tmp_path: Path, sig: int, twice: bool) -> None:
    """One signal stops every node with exit 0; a second one during the shutdown (an impatient user, an
    init system repeating SIGTERM) lets the stop finish, with no traceback."""
    argv = [sys.executable, "-m", "deder_training.cli", "up", "--checkpoint", str(tiny_checkpoint),
            "--log-dir", str(tmp_path)]
    proc = subprocess.Popen(argv, env=ros_env(random.randint(101, 232)), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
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


def test_no_empty_scratch_folder_is_left_per_run(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """A policy folder carries its kg_config.json: nothing is written, so no `deder-kg-*` folder stays; a
    pipeline seed folder without one gets a scratch folder holding it (removed at exit)."""
    import shutil
    import tempfile

    before = set(Path(tempfile.gettempdir()).glob("deder-kg-*"))
    overrides = stack_overrides(tiny_checkpoint)
    assert set(Path(tempfile.gettempdir()).glob("deder-kg-*")) == before
    assert overrides["kg_node"]["checkpoint"] == str(tiny_checkpoint.resolve())
    bare = tmp_path / "seed0"  # the layout of a pipeline seed folder: reasoner/final, planner/final
    for part in ("reasoner", "planner"):
        shutil.copytree(tiny_checkpoint / part, bare / part / "final")
    scratch = Path(stack_overrides(bare)["kg_node"]["checkpoint"])
    assert (scratch / "kg_config.json").is_file() and scratch.parent.name.startswith("deder-kg-")


def test_a_pipeline_output_folder_resolves_to_its_first_seeds_policy(tiny_checkpoint: Path, tmp_path: Path) -> None:
    """`deder up --checkpoint runs/default` (the docs' first example) takes the exported seed<N>/policy
    of the lowest seed; a folder with none of the layouts is named in the error."""
    import shutil

    from deder_training.evaluation.policy_dir import resolve

    run = tmp_path / "runs" / "default"
    for seed in (2, 0):
        shutil.copytree(tiny_checkpoint, run / f"seed{seed}" / "policy")
    (run / "seed1").mkdir()  # a seed still training: no exported policy yet
    found = resolve(run)
    assert found.kg_dir == run.resolve() / "seed0" / "policy"
    assert found.reasoner_dir == run.resolve() / "seed0" / "policy" / "reasoner"
    with pytest.raises(FileNotFoundError, match="pipeline output folder"):
        resolve(tmp_path)
