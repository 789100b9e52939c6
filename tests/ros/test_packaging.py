"""``ros2 run`` / ``ros2 launch`` compatibility: a colcon-style install of each node package lays out the
ament index, ``lib/<pkg>/<executable>``, config and launch files where ROS tools look for them."""

from __future__ import annotations

import os
import py_compile
import subprocess
import sys
from pathlib import Path

import pytest

from deder_training.ros.graph import ros_env

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = {"deder_kg_node": "kg_node", "deder_reasoner_node": "reasoner_node", "deder_planner_node": "planner_node"}


@pytest.fixture(scope="module")
def prefix(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Install the node packages the way colcon's ament_python build does (setup.cfg honoured)."""
    prefix = tmp_path_factory.mktemp("install")
    for package in PACKAGES:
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


def test_stack_launch_file_is_installed(prefix: Path) -> None:
    launch = prefix / "share/deder_planner_node/launch/deder_stack.launch.py"
    py_compile.compile(str(launch), doraise=True)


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
