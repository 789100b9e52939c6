"""Bring-up without ``ros2 launch``: start the three DeDer nodes as processes (or all in one process),
each with its package's ``config/<node>.yaml`` plus overrides, and shut them down cleanly.

reasoner_node and planner_node are managed (lifecycle) nodes: they start with ``autostart:=false`` and
:meth:`Bringup.activate` configures both (their checkpoints load in parallel), then activates them, so a
bad checkpoint fails the bring-up at configure, before anything is served; kg_node is a plain node.

Each child gets its own process group, so a Ctrl-C in the terminal reaches the manager, which then sends
SIGINT to every child (rclpy's own clean shutdown), escalating to SIGTERM and SIGKILL after a grace period.
"""

from __future__ import annotations

import importlib.util
import os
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
MANAGED = ("reasoner_node", "planner_node")  # lifecycle nodes, configured and activated by Bringup.activate
ACTIVATION_ORDER = ("planner_node", "reasoner_node")  # downstream first: no rationale set goes unheard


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
    transition_timeout_s: float = 180.0  # per transition, including process start-up and checkpoint load

    def start(self, activate: bool = True) -> Bringup:
        """Start the nodes and (``activate``) configure and activate the managed ones; returns self (use
        as a context manager to always stop them).

        Raises:
            LifecycleError: as :meth:`activate`; the children are stopped first.
        """
        self._tmp = tempfile.TemporaryDirectory(prefix="deder-up-")
        tmp = Path(self._tmp.name)
        logs = self.log_dir or tmp
        logs.mkdir(parents=True, exist_ok=True)
        overrides = {node: dict(params) for node, params in self.overrides.items()}
        for node in MANAGED:  # always driven from here, whatever --set says
            overrides.setdefault(node, {})["autostart"] = False
        extra = write_overrides(tmp, overrides)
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
        if activate:
            try:
                self.activate()
            except BaseException:  # a refused transition, or Ctrl-C while the checkpoints load
                self.stop()
                raise
        return self

    def activate(self, timeout_s: float | None = None) -> None:
        """Configure reasoner_node and planner_node (in parallel), then activate them.

        Returns early, without raising, when a child process has exited: the caller reports that the
        usual way (:meth:`failed`, :meth:`log_text`).

        Raises:
            LifecycleError: a node refused a transition (a bad checkpoint fails configure) or did not
                answer in time; the message names the node and quotes its reason.
        """
        from deder_training.ros.lifecycle_client import LifecycleClient, LifecycleError

        timeout_s = self.transition_timeout_s if timeout_s is None else timeout_s
        domain = (self.env or os.environ).get("ROS_DOMAIN_ID")

        def exited() -> str | None:
            gone = self.failed()
            return ", ".join(f"{name} exited with code {rc}" for name, rc in gone.items()) or None

        client = LifecycleClient("deder_up_lifecycle", domain_id=int(domain) if domain else None)
        try:
            client.change_states(MANAGED, "configure", timeout_s, exited)
            for node in ACTIVATION_ORDER:
                client.change_state(node, "activate", timeout_s, exited)
        except LifecycleError as err:
            if self.failed():
                return
            if err.transition == "configure" and not err.reason:  # quote the child's own log line instead
                logged = self.logged_failure(err.node)
                if logged:
                    raise LifecycleError(err.node, err.transition, f"{err}: {logged}", logged) from err
            raise
        finally:
            client.close()

    def logged_failure(self, node: str) -> str:
        """The reason ``node`` logged for its last failed transition ("" when none is in its log)."""
        label = "stack" if self.single_process else node
        if label not in self.procs:
            return ""
        marker = f"[{node}]: "
        found = ""
        for line in self.log_text(label).splitlines():
            _head, sep, text = line.partition(marker)
            if sep and text.startswith("configure failed: "):
                found = text[len("configure failed: "):]
        return found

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
        """Start and activate the stack; stops it again when it does not come up.

        Raises:
            LifecycleError: as :meth:`activate`.
            RuntimeError: a node process exited during the bring-up (its log tail in the message).
        """
        self.start()
        gone = self.failed()
        if gone:
            name, rc = next(iter(gone.items()))
            message = f"{name} exited with code {rc}:\n{self.log_text(name)[-2000:]}"
            self.stop()
            raise RuntimeError(message)
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()



def stack_overrides(checkpoint: Path | str) -> dict[str, dict[str, Any]]:
    """Node parameters that point the three nodes at one DederPolicy directory (``deder_training.evaluation.policy_dir.resolve``);
    the nodes read its serving.json themselves."""
    from deder_training.ros.layout import node_overrides

    return node_overrides(checkpoint)[1]
