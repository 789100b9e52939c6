"""``ros2 run`` / ``ros2 launch`` compatibility: a colcon-style install of each node package lays out the
ament index, ``lib/<pkg>/<executable>``, config and launch files where ROS tools look for them; the shared
glue (deder_ros_common) and the stack's bring-up (deder_bringup) install beside them."""

from __future__ import annotations

import os
import py_compile
import subprocess
import sys
from pathlib import Path

import pytest

from deder_training.ros.graph_client import ros_env

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = {"deder_kg_node": "kg_node", "deder_reasoner_node": "reasoner_node", "deder_planner_node": "planner_node"}
INSTALLED = ("deder_ros_common", *PACKAGES, "deder_bringup")  # what the prefix holds, in dependency order
STACK_LAUNCH = "share/deder_bringup/launch/deder_stack.launch.py"


@pytest.fixture(scope="module")
def prefix(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Install the packages the way colcon's ament_python build does (setup.cfg honoured)."""
    prefix = tmp_path_factory.mktemp("install")
    for package in INSTALLED:
        build = tmp_path_factory.mktemp(f"build_{package}")
        subprocess.run(
            [sys.executable, "setup.py", "-q", "build", "--build-base", str(build), "install", "--prefix",
             str(prefix), "--record", str(build / "files.txt"), "--single-version-externally-managed"],
            cwd=ROOT / "src" / package, check=True, capture_output=True, timeout=120,
        )
    return prefix


@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_ament_layout(prefix: Path, package: str) -> None:
    node = PACKAGES[package]
    assert (prefix / "share/ament_index/resource_index/packages" / package).is_file()
    assert (prefix / "share" / package / "package.xml").is_file()
    assert (prefix / "share" / package / "config" / f"{node}.yaml").is_file()
    launch = prefix / "share" / package / "launch" / f"{node}.launch.py"
    py_compile.compile(str(launch), doraise=True)  # launch_ros itself is not on PyPI; the file must parse
    assert os.access(prefix / "lib" / package / node, os.X_OK)


@pytest.mark.parametrize("package", ["deder_ros_common", "deder_bringup"])
def test_support_packages_are_in_the_ament_index(prefix: Path, package: str) -> None:
    assert (prefix / "share/ament_index/resource_index/packages" / package).is_file()
    assert (prefix / "share" / package / "package.xml").is_file()


def test_stack_launch_file_is_installed(prefix: Path) -> None:
    launch = prefix / STACK_LAUNCH
    py_compile.compile(str(launch), doraise=True)
    assert not (prefix / "share/deder_planner_node/launch/deder_stack.launch.py").exists()  # bring-up's, not a node's


def test_installed_executable_runs_and_fails_cleanly(prefix: Path, tmp_path: Path) -> None:
    """What ``ros2 run deder_reasoner_node reasoner_node`` executes: exits 1 naming the bad checkpoint."""
    exe = prefix / "lib/deder_reasoner_node/reasoner_node"
    out = subprocess.run([str(exe), "--ros-args", "-p", f"checkpoint:={tmp_path / 'missing'}"],
                         env=ros_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "does not exist" in out.stdout + out.stderr


def test_bringup_prefers_the_ament_share_directory(prefix: Path) -> None:
    code = ("from deder_training.ros.bringup import config_file; print(config_file('kg_node'))")
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == str(prefix / "share/deder_kg_node/config/kg_node.yaml"), out.stderr


_LAUNCH = """
import sys
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource

service = LaunchService(argv=sys.argv[2:])
service.include_launch_description(LaunchDescription([IncludeLaunchDescription(
    PythonLaunchDescriptionSource(sys.argv[1]),
    launch_arguments=[tuple(a.split(":=", 1)) for a in sys.argv[2:]])]))
sys.exit(service.run())
"""


def _started(lines: list[str], executable: str) -> list[int]:
    """The pids launch reports for ``executable`` ("[INFO] [kg_node-1]: process started with pid [123]")."""
    return [int(line.rsplit("[", 1)[1].rstrip("]\n")) for line in lines
            if f"[{executable}-" in line and "process started with pid" in line]


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("respawn", [False, True])
def test_stack_launch_file_under_real_launch(prefix: Path, tiny_checkpoint: Path, respawn: bool) -> None:
    """Jazzy's ``launch``/``launch_ros`` (not on PyPI: runs where a ROS install provides them) on the stack
    file: a killed node stops the other two, or with ``respawn:=true`` comes back while they keep running."""
    pytest.importorskip("launch_ros", reason="launch_ros comes with a ROS install, not from PyPI")
    import signal
    import time

    launch_file = prefix / STACK_LAUNCH
    env = ros_env(base=dict(os.environ, AMENT_PREFIX_PATH=os.pathsep.join(
        [str(prefix), os.environ.get("AMENT_PREFIX_PATH", sys.prefix)])))
    argv = [sys.executable, "-c", _LAUNCH, str(launch_file), f"checkpoint:={tiny_checkpoint}",
            f"respawn:={str(respawn).lower()}"]
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        def read_until(done, timeout_s: float) -> None:
            deadline = time.monotonic() + timeout_s
            while not done():
                assert time.monotonic() < deadline, "".join(lines[-40:])
                line = proc.stdout.readline()
                assert line, "launch ended early:\n" + "".join(lines[-40:])
                lines.append(line)

        read_until(lambda: sum("ready" in line for line in lines) >= 3, 180)
        victim = _started(lines, "reasoner_node")[0]
        os.kill(victim, signal.SIGKILL)
        if respawn:
            read_until(lambda: len(_started(lines, "reasoner_node")) == 2
                       and sum("ready" in line for line in lines) >= 4, 180)
            assert proc.poll() is None
            for executable in ("kg_node", "planner_node"):
                os.kill(_started(lines, executable)[0], 0)  # still the first process: not restarted
            proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
        lines += rest.splitlines(keepends=True)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = "".join(lines)
    for executable in ("kg_node", "planner_node"):
        pid = _started(lines, executable)[0]
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text().lower()
    for executable in ("kg_node", "planner_node"):  # stopped by launch's SIGINT, cleanly (exit 0)
        clean = [line for line in lines if f"[{executable}-" in line and "process has finished cleanly" in line]
        assert clean, text[-3000:]
    assert len(_started(lines, "reasoner_node")) == (2 if respawn else 1), text[-3000:]


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("package", sorted(PACKAGES))
def test_node_launch_file_under_real_launch(prefix: Path, tiny_checkpoint: Path, tmp_path: Path, package: str) -> None:
    """``ros2 launch <pkg> <node>.launch.py params_file:=...`` under Jazzy's ``launch``/``launch_ros`` (where a
    ROS install provides them): the node serves (a managed one driven through configure and activate by the
    shared lifecycle handlers), and a SIGINT to launch stops it cleanly."""
    pytest.importorskip("launch_ros", reason="launch_ros comes with a ROS install, not from PyPI")
    import signal
    import time

    import yaml

    node = PACKAGES[package]
    checkpoint = tiny_checkpoint if node == "kg_node" else tiny_checkpoint / node[:-5]
    params = tmp_path / f"{node}.yaml"
    params.write_text(yaml.safe_dump({node: {"ros__parameters": {"checkpoint": str(checkpoint)}}}))
    env = ros_env(base=dict(os.environ, AMENT_PREFIX_PATH=os.pathsep.join(
        [str(prefix), os.environ.get("AMENT_PREFIX_PATH", sys.prefix)])))
    launch_file = prefix / "share" / package / "launch" / f"{node}.launch.py"
    proc = subprocess.Popen([sys.executable, "-c", _LAUNCH, str(launch_file), f"params_file:={params}"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + 180
        while not any("ready" in line for line in lines):
            assert time.monotonic() < deadline, "".join(lines[-40:])
            line = proc.stdout.readline()
            assert line, "launch ended early:\n" + "".join(lines[-40:])
            lines.append(line)
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
        lines += rest.splitlines(keepends=True)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    text = "".join(lines)
    assert any(f"[{node}-" in line and "process has finished cleanly" in line for line in lines), text[-3000:]
    assert f"ready: {checkpoint.resolve()}" in text, text[-3000:]
