"""Driving managed (lifecycle) nodes from ordinary code: ``lifecycle_msgs/srv/ChangeState`` and
``GetState`` on ``/<node>/change_state`` and ``/<node>/get_state``, with timeouts (waits for the services,
never fixed sleeps), and the reason a transition failed, read from the node's ``/diagnostics`` report.

``deder up`` (``Bringup.activate``) uses it to configure and activate reasoner_node and planner_node; a
robot's own bring-up code or a test can do the same::

    with LifecycleClient(domain_id=7) as lc:
        lc.change_state("reasoner_node", "configure")   # -> "inactive", or LifecycleError with the reason
        lc.change_state("reasoner_node", "activate")    # -> "active"
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from deder_msgs_py.topics import DIAGNOSTICS_TOPIC

# The state a successful transition ends in (the "shutdown" label works from every primary state).
GOAL_STATES = {"configure": "inactive", "activate": "active", "deactivate": "inactive",
               "cleanup": "unconfigured", "shutdown": "finalized"}
REASON_WAIT_S = 2.0  # after a refusal, how long to wait for the node's report that names the reason


class LifecycleError(RuntimeError):
    """A managed node refused a transition, or did not answer in time.

    Attributes:
        node: the node's name; transition: the transition asked for; reason: the node's own reason
            (its ``configure_error`` on /diagnostics) or "".
    """

    def __init__(self, node: str, transition: str, message: str, reason: str = "") -> None:
        super().__init__(message)
        self.node, self.transition, self.reason = node, transition, reason


class LifecycleClient:
    """A private rclpy context and node that call the lifecycle services of other nodes; spins in a thread.

    Args:
        name: this client's node name.
        domain_id: the ROS domain (None: ``$ROS_DOMAIN_ID``).
    """

    def __init__(self, name: str = "deder_lifecycle", domain_id: int | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from lifecycle_msgs.msg import TransitionEvent

        from deder_training.ros.graph_client import PrivateNode

        self._TransitionEvent = TransitionEvent
        self._private = PrivateNode(name, domain_id)
        self.context, self.node = self._private.context, self._private.node
        self._clients: dict[tuple[str, str], Any] = {}
        self._cond = threading.Condition()
        self._reports: dict[str, tuple[float, dict[str, str]]] = {}  # node -> (receipt time, key/values)
        self._events: dict[str, list[tuple[str, str]]] = {}  # node -> (start, goal) of each transition event
        self._event_subs: dict[str, Any] = {}
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS_TOPIC, self._on_diag, 50)
        self._private.spin_in_background()

    def _on_diag(self, msg: Any) -> None:
        with self._cond:
            for status in msg.status:
                if status.name.startswith("deder/"):
                    values = {kv.key: kv.value for kv in status.values}
                    self._reports[status.name[len("deder/"):]] = (time.monotonic(), values)
            self._cond.notify_all()

    def _client(self, node: str, service: str) -> Any:
        from lifecycle_msgs.srv import ChangeState, GetState

        key = (node, service)
        if key not in self._clients:
            srv_type = ChangeState if service == "change_state" else GetState
            self._clients[key] = self.node.create_client(srv_type, f"/{node}/{service}")
        return self._clients[key]

    def _send(self, node: str, service: str, request: Any, deadline: float, what: str,
              abort: Callable[[], str | None] | None) -> Any:
        """Wait for ``/<node>/<service>`` until ``deadline`` and send ``request``; returns the future."""
        client = self._client(node, service)
        while not client.wait_for_service(timeout_sec=min(0.5, max(0.01, deadline - time.monotonic()))):
            if time.monotonic() > deadline or (abort and abort()):
                raise self._gave_up(node, what, f"/{node}/{service} service", deadline, abort)
        return client, client.call_async(request)

    def _receive(self, node: str, sent: Any, deadline: float, what: str,
                 abort: Callable[[], str | None] | None) -> Any:
        """The answer to a request :meth:`_send` sent, by ``deadline``."""
        client, future = sent
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        while not done.wait(min(0.5, max(0.01, deadline - time.monotonic()))):
            if time.monotonic() > deadline or (abort and abort()):
                client.remove_pending_request(future)
                raise self._gave_up(node, what, "answer", deadline, abort)
        return future.result()

    def _gave_up(self, node: str, what: str, stage: str, deadline: float,
                 abort: Callable[[], str | None] | None) -> LifecycleError:
        why = abort() if abort else None
        if why:  # e.g. the node's process exited
            return LifecycleError(node, what, f"{node}: {what}: {why}")
        return LifecycleError(node, what, f"{node}: {what}: no {stage} in time (is {node} running, in this "
                                          f"ROS domain?)")

    def get_state(self, node: str, timeout_s: float = 10.0, abort: Callable[[], str | None] | None = None) -> str:
        """The current state label of ``node`` (``unconfigured``, ``inactive``, ``active``, ...).

        Raises:
            LifecycleError: no answer within ``timeout_s``.
        """
        from lifecycle_msgs.srv import GetState

        deadline = time.monotonic() + timeout_s
        sent = self._send(node, "get_state", GetState.Request(), deadline, "get_state", abort)
        return self._receive(node, sent, deadline, "get_state", abort).current_state.label

    def change_state(self, node: str, transition: str, timeout_s: float = 120.0,
                     abort: Callable[[], str | None] | None = None) -> str:
        """Take ``node`` through ``transition`` (``configure``, ``activate``, ``deactivate``, ``cleanup``,
        ``shutdown``); returns the state it ended in.

        Raises:
            LifecycleError: the node refused (its reason quoted when it reports one on /diagnostics) or did
                not answer within ``timeout_s`` (which covers the configure's checkpoint load).
        """
        self.change_states([node], transition, timeout_s, abort)
        return GOAL_STATES[transition]

    def change_states(self, nodes: Sequence[str], transition: str, timeout_s: float = 120.0,
                      abort: Callable[[], str | None] | None = None) -> None:
        """``change_state`` on several nodes at once: every request is sent before any answer is awaited,
        so their configures load checkpoints in parallel.

        Raises:
            LifecycleError: the first node (in ``nodes`` order) whose transition failed.
        """
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        if transition not in GOAL_STATES:
            raise ValueError(f"unknown lifecycle transition {transition!r}; expected one of {sorted(GOAL_STATES)}")
        asked = time.monotonic()
        deadline = asked + timeout_s
        request = ChangeState.Request(transition=Transition(label=transition))  # rcl resolves the label
        sent = {node: self._send(node, "change_state", request, deadline, transition, abort) for node in nodes}
        refused = [node for node in nodes if not self._receive(node, sent[node], deadline, transition, abort).success]
        if refused:
            node = refused[0]
            reason = self._reason_since(node, asked) if transition == "configure" else ""
            state = self.get_state(node, 10.0, abort)
            message = f"{node}: {transition} failed (state {state!r})" + (f": {reason}" if reason else "")
            raise LifecycleError(node, transition, message, reason)

    def _reason_since(self, node: str, since: float) -> str:
        """The ``configure_error`` of a /diagnostics report ``node`` sent after ``since`` (a failing node
        reports at once), waiting at most REASON_WAIT_S for it."""
        def reason() -> str:
            received, values = self._reports.get(node, (0.0, {}))
            return values.get("configure_error", "") if received >= since else ""

        with self._cond:
            self._cond.wait_for(lambda: bool(reason()), REASON_WAIT_S)
            return reason()

    def watch(self, node: str, timeout_s: float = 10.0) -> None:
        """Start recording ``node``'s ``/<node>/transition_event`` (read with :meth:`events`); returns once
        the subscription has matched the node's publisher, so no later transition is missed.

        Raises:
            LifecycleError: the node's transition_event publisher never appeared.
        """
        from deder_training.ros.graph_client import GraphTimeout, wait_until

        def on_event(msg: Any) -> None:
            with self._cond:
                self._events[node].append((msg.start_state.label, msg.goal_state.label))
                self._cond.notify_all()

        with self._cond:
            self._events.setdefault(node, [])
        if node not in self._event_subs:
            # Depth 10 and reliable, as rcl_lifecycle publishes them.
            self._event_subs[node] = self.node.create_subscription(
                self._TransitionEvent, f"/{node}/transition_event", on_event, 10)
        try:
            wait_until(lambda: self._event_subs[node].get_publisher_count() > 0, timeout_s,
                       f"/{node}/transition_event")
        except GraphTimeout as err:
            raise LifecycleError(node, "watch", f"{node}: {err}") from err

    def events(self, node: str) -> list[tuple[str, str]]:
        """(start state, goal state) of every transition event of ``node`` since :meth:`watch`."""
        with self._cond:
            return list(self._events.get(node, []))

    def wait_events(self, node: str, count: int, timeout_s: float = 10.0) -> list[tuple[str, str]]:
        """The first ``count`` transition events of ``node`` once that many have arrived.

        Raises:
            LifecycleError: fewer arrived within ``timeout_s``.
        """
        with self._cond:
            if not self._cond.wait_for(lambda: len(self._events.get(node, [])) >= count, timeout_s):
                raise LifecycleError(node, "watch", f"{node}: {len(self._events.get(node, []))} of {count} "
                                                    f"transition events within {timeout_s:.1f} s")
            return list(self._events[node][:count])

    def report(self, node: str) -> dict[str, str]:
        """The key/values of ``node``'s latest /diagnostics report ({} before the first)."""
        with self._cond:
            return dict(self._reports.get(node, (0.0, {}))[1])

    def wait_report(self, node: str, predicate: Callable[[dict[str, str]], bool], timeout_s: float = 10.0,
                    since: float | None = None) -> dict[str, str]:
        """``node``'s latest /diagnostics key/values once they satisfy ``predicate`` (and, with ``since``, a
        ``time.monotonic()`` value, once they were received after it).

        Raises:
            LifecycleError: no such report within ``timeout_s``.
        """
        def ok() -> bool:
            received, values = self._reports.get(node, (-1.0, {}))
            return received >= (since if since is not None else -1.0) and received >= 0 and predicate(values)

        with self._cond:
            if not self._cond.wait_for(ok, timeout_s):
                raise LifecycleError(node, "report", f"{node}: /diagnostics never satisfied the check within "
                                                     f"{timeout_s:.1f} s; last: {self._reports.get(node)}")
            return dict(self._reports[node][1])

    def close(self) -> None:
        """Stop spinning and release the private context."""
        self._private.close()

    def __enter__(self) -> LifecycleClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
