"""Bring-up without ``ros2 launch``: start the three DeDer nodes as processes (or all in one process),
each with its package's ``config/<node>.yaml`` plus overrides, and shut them down cleanly.

Each child gets its own process group, so a Ctrl-C in the terminal reaches the manager, which then sends
SIGINT to every child (rclpy's own clean shutdown), escalating to SIGTERM and SIGKILL after a grace period.
"""

from __future__ import annotations

import atexit
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

NODES: dict[str, tuple[str, str]] = {  # node name -> (package, module)
    "kg_node": ("deder_kg_node", "deder_kg_node.kg_node"),
    "reasoner_node": ("deder_reasoner_node", "deder_reasoner_node.reasoner_node"),
    "planner_node": ("deder_planner_node", "deder_planner_node.planner_node"),
}
STACK_MODULE = "deder_training.ros.stack"  # the single-process bring-up of the same three nodes


def _die_with_parent() -> None:
    """In the child before exec: ask Linux to SIGTERM it if the manager dies without stopping it."""
    if sys.platform.startswith("linux"):
        import ctypes

        pr_set_pdeathsig = 1
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(pr_set_pdeathsig, signal.SIGTERM)


def config_file(node: str) -> Path:
    """The shipped params file of ``node``: the ament share dir if installed, else the source package."""
    package, _ = NODES[node]
    try:
        from ament_index_python.packages import get_package_share_directory

        shared = Path(get_package_share_directory(package)) / "config" / f"{node}.yaml"
        if shared.is_file():
            return shared
    except (ImportError, LookupError, ValueError, OSError):  # no ament index (pip-only install)
        pass
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        raise FileNotFoundError(f"package {package!r} is not installed")
    source = Path(spec.origin).resolve().parent.parent / "config" / f"{node}.yaml"
    if not source.is_file():
        raise FileNotFoundError(f"no params file for {node}: looked for {source}")
    return source


def write_overrides(directory: Path, overrides: dict[str, dict[str, Any]]) -> Path:
    """A ROS params file ``<node>: ros__parameters: {...}`` layered after the shipped ones."""
    path = directory / "overrides.yaml"
    data = {node: {"ros__parameters": params} for node, params in overrides.items() if params}
    path.write_text(yaml.safe_dump(data, sort_keys=True))
    return path


def node_command(module: str, params_files: list[Path], python: str = sys.executable) -> list[str]:
    """argv of one node process: ``python -m <module> --ros-args --params-file ...``."""
    argv = [python, "-m", module, "--ros-args"]
    for path in params_files:
        argv += ["--params-file", str(path)]
    return argv


@dataclass
class Bringup:
    """The running stack: child processes, their logs, and a clean stop."""

    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    single_process: bool = False
    env: dict[str, str] | None = None
    log_dir: Path | None = None
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)

    def start(self) -> Bringup:
        """Start the nodes; returns self (use as a context manager to always stop them)."""
        self._tmp = tempfile.TemporaryDirectory(prefix="deder-up-")
        tmp = Path(self._tmp.name)
        logs = self.log_dir or tmp
        logs.mkdir(parents=True, exist_ok=True)
        extra = write_overrides(tmp, self.overrides)
        groups = [(STACK_MODULE, list(NODES))] if self.single_process else [(NODES[n][1], [n]) for n in NODES]
        for module, names in groups:
            files = [config_file(n) for n in names] + [extra]
            label = "stack" if self.single_process else names[0]
            log = open(logs / f"{label}.log", "w")  # noqa: SIM115 - closed in stop()
            self.procs[label] = subprocess.Popen(
                node_command(module, files), env=self.env, stdout=log, stderr=subprocess.STDOUT,
                start_new_session=True,  # our own Ctrl-C handling decides the shutdown order
                preexec_fn=_die_with_parent,
            )
            self.procs[label].log_file = log  # type: ignore[attr-defined]
            self.procs[label].log_path = logs / f"{label}.log"  # type: ignore[attr-defined]
        return self

    def failed(self) -> dict[str, int]:
        """Children that have already exited, with their exit codes."""
        return {name: p.returncode for name, p in self.procs.items() if p.poll() is not None}

    def log_text(self, name: str) -> str:
        """What a child has written so far."""
        proc = self.procs[name]
        proc.log_file.flush()  # type: ignore[attr-defined]
        return Path(proc.log_path).read_text(errors="replace")  # type: ignore[attr-defined]

    def pids(self) -> list[int]:
        """Process ids of the running children (for resident-memory accounting)."""
        return [p.pid for p in self.procs.values() if p.poll() is None]

    def stop(self, grace_s: float = 10.0) -> dict[str, int]:
        """SIGINT every child, then SIGTERM/SIGKILL stragglers; returns each child's exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p in self.procs.values() if p.poll() is None]
            if not alive:
                break
            for proc in alive:
                try:
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + grace_s
            for proc in alive:
                try:
                    proc.wait(timeout=max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass
        codes = {name: p.wait() for name, p in self.procs.items()}
        for proc in self.procs.values():
            proc.log_file.close()  # type: ignore[attr-defined]
        if hasattr(self, "_tmp"):
            self._tmp.cleanup()
        return codes

    def __enter__(self) -> Bringup:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()



def stack_overrides(checkpoint: Path | str, scratch: Path | None = None) -> dict[str, dict[str, Any]]:
    """Node parameters that point the three nodes at one trained policy (see ``layout.resolve``)."""
    from deder_training.ros.layout import node_overrides

    if scratch is not None:
        return node_overrides(checkpoint, scratch)
    # A scratch folder only when kg_config.json has to be written; removed when this process exits.
    scratch = Path(tempfile.mkdtemp(prefix="deder-kg-"))
    try:
        overrides = node_overrides(checkpoint, scratch)
    finally:
        if not any(scratch.iterdir()):
            scratch.rmdir()
    if scratch.exists():
        atexit.register(shutil.rmtree, scratch, ignore_errors=True)
    return overrides
