"""A node given a bad checkpoint or a bad parameter logs why and exits non-zero at start-up."""

from __future__ import annotations

from pathlib import Path

import pytest
from ros_harness import NODE_MODULES, run_node_once

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("node", ["reasoner_node", "planner_node"])
def test_missing_checkpoint_directory_exits_1(node: str, domain_env: dict, tmp_path: Path) -> None:
    missing = tmp_path / "nope"
    out = run_node_once(NODE_MODULES[node], node, {"checkpoint": str(missing)}, domain_env, tmp_path)
    assert out.returncode == 1, out.stdout
    assert "cannot start" in out.stdout and "does not exist" in out.stdout and str(missing) in out.stdout


def test_corrupt_checkpoint_exits_1(tiny_checkpoint: Path, domain_env: dict, tmp_path: Path) -> None:
    import shutil

    broken = tmp_path / "planner"
    shutil.copytree(tiny_checkpoint / "planner", broken)
    (broken / "model.safetensors").write_bytes(b"not a safetensors file")
    out = run_node_once(NODE_MODULES["planner_node"], "planner_node", {"checkpoint": str(broken)}, domain_env, tmp_path)
    assert out.returncode == 1, out.stdout
    assert "corrupt" in out.stdout and "model.safetensors" in out.stdout


def test_wrong_kind_of_checkpoint_exits_1(tiny_checkpoint: Path, domain_env: dict, tmp_path: Path) -> None:
    out = run_node_once(NODE_MODULES["reasoner_node"], "reasoner_node",
                        {"checkpoint": str(tiny_checkpoint / "planner")}, domain_env, tmp_path)
    assert out.returncode == 1, out.stdout
    assert "expected 'reasoning_policy'" in out.stdout


def test_bad_parameter_exits_1(tiny_checkpoint: Path, domain_env: dict, tmp_path: Path) -> None:
    out = run_node_once(NODE_MODULES["planner_node"], "planner_node",
                        {"checkpoint": str(tiny_checkpoint / "planner"), "num_beams": 0}, domain_env, tmp_path)
    assert out.returncode == 1, out.stdout
    assert "num_beams" in out.stdout and "expected an integer >= 1" in out.stdout


def test_kg_node_bad_checkpoint_exits_1(domain_env: dict, tmp_path: Path) -> None:
    out = run_node_once(NODE_MODULES["kg_node"], "kg_node", {"checkpoint": str(tmp_path / "none")}, domain_env, tmp_path)
    assert out.returncode == 1, out.stdout
    assert "cannot start" in out.stdout


def test_kg_node_starts_on_a_config_without_delta_and_stops_on_sigint(domain_env: dict, tmp_path: Path) -> None:
    """δ = None in kg_config.json (the encoder's default) becomes that number; SIGINT exits 0."""
    import signal
    import subprocess
    import sys

    import yaml

    ckpt = tmp_path / "policy"
    ckpt.mkdir()
    (ckpt / "kg_config.json").write_text('{"encoder": "lexical"}')
    params = tmp_path / "kg.yaml"
    params.write_text(yaml.safe_dump({"kg_node": {"ros__parameters": {"checkpoint": str(ckpt)}}}))
    proc = subprocess.Popen([sys.executable, "-m", NODE_MODULES["kg_node"], "--ros-args", "--params-file", str(params)],
                            env=domain_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()
        assert "ready" in line and "delta=0.15" in line, line
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0


@pytest.mark.parametrize("node", ["kg_node", "reasoner_node", "planner_node"])
def test_a_loaded_node_stops_within_2_s_of_sigint_right_after_ready(
        node: str, tiny_checkpoint: Path, domain_env: dict) -> None:
    """A node with torch and its model loaded exits 0 well inside launch's SIGTERM escalation (5 s), also
    when the SIGINT comes the moment it says "ready", and prints nothing from a half-built executor."""
    import signal
    import subprocess
    import sys
    import time

    proc = subprocess.Popen([sys.executable, "-m", NODE_MODULES[node], "--ros-args", "-p",
                             f"checkpoint:={tiny_checkpoint if node == 'kg_node' else tiny_checkpoint / node[:-5]}"],
                            env=domain_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline()
        assert "ready" in line, line
        sent = time.monotonic()
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0 and took < 2.0, (took, rest)
    assert "Traceback" not in rest and "Exception ignored" not in rest, rest
