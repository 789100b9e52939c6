"""Helpers for the managed (lifecycle) nodes, reasoner_node and planner_node: the state label, driving the
node through configure and activate itself (``autostart``), a failed transition reported in one line, and
the state on ``/diagnostics``. docs/ros.md, "Managed (lifecycle) nodes"."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.lifecycle import TransitionCallbackReturn

from deder_ros_common.entry import StartupError
from deder_ros_common.health import NodeHealth

# One checkpoint load at a time per process: transformers' lazy imports are not thread-safe, and two
# configures run in parallel when a manager drives the nodes of one process (``deder up
# --single-process``) at once ("cannot import name 'GPT2Config' from 'transformers'" otherwise).
CHECKPOINT_LOAD_LOCK = threading.Lock()


def lifecycle_state(node: Any) -> str:
    """The label of a lifecycle node's current state (``unconfigured``, ``configuring``, ``active``, ...).

    Jazzy's rclpy has no public getter; the state machine it wraps is the one the services report.
    """
    return node._state_machine.current_state[1]


def report_lifecycle(node: Any, health: NodeHealth, error: Callable[[], str]) -> None:
    """Add the lifecycle state (and why the last configure failed, if it did) to ``node``'s /diagnostics.

    Every report carries ``("state", <label>)`` and, after a failed configure, ``("configure_error",
    <reason>)``. Outside ``active`` the status message names the state instead of "serving", and a failed
    configure is reported at ERROR level, so a manager watching /diagnostics sees why a node is not up.
    """

    def label(status: DiagnosticStatus) -> None:
        state, reason = lifecycle_state(node), error()
        if state == "active":
            return
        if reason:
            status.level, status.message = DiagnosticStatus.ERROR, f"{state}: configure failed: {reason}"
        else:
            status.message = f"{state}: not serving"

    health.add_source(lambda: [("state", lifecycle_state(node))]
                      + ([("configure_error", error())] if error() else []))
    health.add_labeller(label)


def autostart(node: Any) -> None:
    """Take ``node`` through configure and activate in place (its ``autostart`` parameter is true), so
    ``ros2 run`` / ``python -m`` serves on its own as an unmanaged node would.

    Raises:
        StartupError: a transition failed; the message is the node's reason (``node.configure_error``),
            which ``run_nodes`` logs as ``cannot start: ...`` before the process exits 1.
    """
    node._deder_autostarting = True  # the node leaves the one log line to run_nodes
    try:
        for name, trigger in (("configure", node.trigger_configure), ("activate", node.trigger_activate)):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                raise StartupError(getattr(node, "configure_error", "") or f"{name} failed")
    finally:
        node._deder_autostarting = False


def transition_failed(node: Any, transition: str, err: BaseException) -> TransitionCallbackReturn:
    """Record and log (one line) why ``transition`` failed; returns ``TransitionCallbackReturn.FAILURE``.

    The node stays in its previous primary state and keeps running, so a manager can see the failure
    (ChangeState answers ``success: false``; /diagnostics carries the reason). Under :func:`autostart`
    nothing is logged here: the StartupError it raises is the one line.
    """
    node.configure_error = str(err) if isinstance(err, StartupError) else f"{type(err).__name__}: {err}"
    if not getattr(node, "_deder_autostarting", False):
        node.get_logger().error(f"{transition} failed: {node.configure_error}")
    node.health.publish()  # an immediate report: a manager reads the reason without waiting a period
    return TransitionCallbackReturn.FAILURE


def log_transition(node: Any, text: str) -> None:
    """Log a transition's info line, except under :func:`autostart`, whose output stays that of an
    unmanaged node (its first line is "ready: ...")."""
    if not getattr(node, "_deder_autostarting", False):
        node.get_logger().info(text)
