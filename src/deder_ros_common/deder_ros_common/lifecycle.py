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


def refuse_unavailable_transitions(node: Any) -> None:
    """Answer every ``change_state`` request: one naming a transition that the current state does not
    offer (``configure`` while active, an unknown id) is refused with ``success: false``, the node staying
    in its state and serving; logged once per (transition, state).

    Jazzy's rclpy raises ``RCLError: Transition is not registered`` from the service callback instead,
    leaving the request unanswered and ending the node's spin (ros2/rclpy#1209, fixed upstream by #1319
    after the pinned release).
    """
    from rclpy._rclpy_pybind11 import RCLError

    service = node._service_change_state
    serve, told = service.callback, set()

    def refuse(request: Any, response: Any, why: str) -> Any:
        wanted = request.transition.label or str(request.transition.id)
        if (wanted, lifecycle_state(node)) not in told:
            told.add((wanted, lifecycle_state(node)))
            node.get_logger().warning(f"refused transition {wanted!r} in state {lifecycle_state(node)!r}: {why} "
                                      "(logged once)")
        response.success = False
        return response

    def change_state(request: Any, response: Any) -> Any:
        offered = node._state_machine.available_transitions  # (id, label, start id, start, goal id, goal)
        wanted = request.transition
        if not any((t[1] == wanted.label) if wanted.label else (t[0] == wanted.id) for t in offered):
            return refuse(request, response, f"not available from it (available: {sorted(t[1] for t in offered)})")
        try:
            return serve(request, response)
        except RCLError as err:  # the state machine refused it after all; nothing has changed
            return refuse(request, response, str(err))

    service.callback = change_state
