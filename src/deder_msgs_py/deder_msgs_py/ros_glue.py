"""ROS glue shared by the three DeDer nodes: QoS profiles, the (episode, step) gate, health counters
published on ``/diagnostics`` and the Jazzy entry-point shape. rclpy is imported lazily so the rest of
``deder_msgs_py`` stays importable (and unit-testable) without a ROS install."""

from __future__ import annotations

import os
import re
import sys
import threading
from collections import Counter, deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

DIAGNOSTICS_TOPIC = "/diagnostics"
MAX_LOGGED_REASONS = 32  # distinct rejection reasons logged per node before going quiet


class StartupError(RuntimeError):
    """A node cannot start (bad parameter, missing or mismatched checkpoint); main() exits non-zero."""


def qos_profile(topic: str) -> Any:
    """The rclpy ``QoSProfile`` for a DeDer topic, built from the plain-data description in topics.py."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    from deder_msgs_py.topics import qos_for

    spec = qos_for(topic)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=int(spec.depth),
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE,
    )


def volatile(profile: Any) -> Any:
    """``profile`` with VOLATILE durability: a reader that also matches default-QoS (volatile) writers."""
    from rclpy.qos import DurabilityPolicy, QoSProfile

    return QoSProfile(history=profile.history, depth=profile.depth, reliability=profile.reliability,
                      durability=DurabilityPolicy.VOLATILE)


class RecentSamples:
    """The last few samples seen, by (source timestamp, payload): one sample that reaches a node through
    two subscriptions of the same topic (a transient-local and a volatile one) is handled once."""

    def __init__(self, size: int = 16) -> None:
        self._keys: deque = deque(maxlen=size)

    def first_time(self, data: str, info: Any) -> bool:
        """True the first time this sample is seen (the message info's ``source_timestamp`` + its text)."""
        stamp = info.get("source_timestamp") if isinstance(info, dict) else getattr(info, "source_timestamp", None)
        key = (stamp, data)
        if stamp is not None and key in self._keys:
            return False
        self._keys.append(key)
        return True


def subscribe_tasks(node: Any, callback: Callable[[Any], None], group: Any) -> None:
    """Read ``/deder/task`` with both durabilities and hand each sample to ``callback`` once.

    The transient-local reader gets a latched task published before the node started; the volatile one
    matches a default-QoS publisher (``create_publisher(String, '/deder/task', 10)``), which a
    transient-local reader would not. A transient-local publisher reaches both readers; RecentSamples
    drops the second copy.
    """
    from std_msgs.msg import String

    from deder_msgs_py.topics import TASK_TOPIC

    recent = RecentSamples()

    def on_sample(msg: Any, info: Any) -> None:
        if recent.first_time(msg.data, info):
            callback(msg)

    qos = qos_profile(TASK_TOPIC)
    for profile in (qos, volatile(qos)):
        node.create_subscription(String, TASK_TOPIC, on_sample, profile, callback_group=group)


class StepGate:
    """Admits (episode, step) tags that move forward; anything older is stale or out of order.

    Stale: from an episode before the current one. Out of order: the current episode, but a step at or
    before the last one admitted (a duplicate or a late arrival).
    """

    def __init__(self) -> None:
        self.episode = -1
        self.step = -1

    def check(self, episode: int, step: int) -> str | None:
        """Return None and advance when the tag is new, else ``"stale"`` or ``"out_of_order"``."""
        if episode < self.episode:
            return "stale"
        if episode == self.episode and step <= self.step:
            return "out_of_order"
        self.episode, self.step = episode, step
        return None


class LatestSlot:
    """Holds the newest admitted input for an inference callback; an unserved older one is superseded.

    ``offer`` is called from a subscription callback, ``take`` from the inference callback (another
    thread under the MultiThreadedExecutor), hence the lock.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._gate = StepGate()
        self._item: Any = None

    def offer(self, episode: int, step: int, item: Any) -> str | None:
        """Store ``item``; returns the drop kind when the new item (or the one it replaced) is dropped."""
        with self._lock:
            kind = self._gate.check(episode, step)
            if kind:
                return kind
            replaced = self._item is not None
            self._item = item
            return "stale" if replaced else None

    def take(self) -> Any:
        """The pending item (or None), leaving the slot empty."""
        with self._lock:
            item, self._item = self._item, None
            return item

    def pending(self) -> bool:
        """Whether an item waits to be taken."""
        with self._lock:
            return self._item is not None


class InferenceLane:
    """A node's inference callback in its own mutually exclusive callback group, entered directly.

    The receiving subscription parks its input (in a :class:`LatestSlot`) and calls :meth:`kick`. When
    the lane's group is idle, the receiving thread enters that group itself, exactly as the executor
    would (``beginning_execution`` / ``ending_execution``), and runs the inference at once. When the group
    is busy, the lane's guard condition is triggered and the executor dispatches the inference as soon as
    the group frees. Either way inference never runs twice at once and always takes the newest input.

    Why: dispatching through the guard condition costs one more executor round per model hop. Measured
    with ``benchmarks/bench_ros.py``, three runs each, alternating: e2e minus stage time was 5.2–6.4 ms
    inline against 6.7–8.3 ms dispatched (three processes), and 4.5–5.6 against 7.6–8.0 ms (single process).
    The receiving subscription belongs in a reentrant group (:attr:`receipt`), so inputs that arrive
    while an inline inference runs are still received, checked, counted and parked.
    """

    def __init__(self, node: Any, callback: Callable[[], None], pending: Callable[[], bool]) -> None:
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup

        self.group = MutuallyExclusiveCallbackGroup()
        self.receipt = ReentrantCallbackGroup()
        self._callback = callback
        self._pending = pending
        self.guard = node.create_guard_condition(callback, self.group)
        self.inline = 0  # inferences started directly by kick()
        self.dispatched = 0  # kicks that found the group busy and left it to the executor

    def kick(self) -> None:
        """Run the inference now if the lane is idle, else have the executor run it when it frees."""
        if not self.group.beginning_execution(self.guard):
            self.dispatched += 1
            self.guard.trigger()
            return
        self.inline += 1
        try:
            self._callback()
        finally:
            self.group.ending_execution(self.guard)
            if self._pending():  # parked while this ran; the executor may have skipped the busy group
                self.guard.trigger()

    def counts(self) -> list[tuple[str, str]]:
        """How inferences were started so far, as /diagnostics key-value pairs (a NodeHealth source)."""
        return [("lane_inline", str(self.inline)), ("lane_dispatched", str(self.dispatched))]


def text_problem(text: Any, max_chars: int) -> str | None:
    """Why a plain-text payload (task, observation) is unusable, or None when it is fine."""
    if not isinstance(text, str):
        return f"expected text, got {type(text).__name__}"
    if not text.strip():
        return "empty text"
    if len(text) > max_chars:
        return f"{len(text)} characters exceeds the limit of {max_chars}"
    if "\x00" in text:
        return "text contains a NUL character"
    return None


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter: default, a validator returning an error text (or None), and a description."""

    default: Any
    check: Callable[[Any], str | None]
    description: str
    read_only: bool = False


def positive_int(value: Any) -> str | None:
    """Validator: an int >= 1."""
    ok = isinstance(value, int) and not isinstance(value, bool) and value >= 1
    return None if ok else f"expected an integer >= 1, got {value!r}"


def positive_float(value: Any) -> str | None:
    """Validator: a number > 0."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0
    return None if ok else f"expected a number > 0, got {value!r}"


def device_name(value: Any) -> str | None:
    """Validator: ``cpu``, ``cuda`` or ``cuda:<index>``."""
    ok = isinstance(value, str) and (value in ("cpu", "cuda") or (value.startswith("cuda:") and value[5:].isdigit()))
    return None if ok else f"expected 'cpu', 'cuda' or 'cuda:<n>', got {value!r}"


def declare_parameters(node: Any, specs: dict[str, ParamSpec], values: dict[str, Any] | None = None) -> dict[str, Any]:
    """Declare and validate parameters (from --params-file or -p); later sets pass the same checks.

    Raises:
        StartupError: a value given at start-up fails its check.
    """
    from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

    values = {} if values is None else values  # a second call adds to the same live dict
    for name, spec in specs.items():
        descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
        values[name] = node.declare_parameter(name, spec.default, descriptor).value
        error = spec.check(values[name])
        if error:
            raise StartupError(f"parameter {name!r}: {error}")

    def on_set(params: list[Any]) -> Any:
        for param in params:
            spec = specs.get(param.name)
            error = spec.check(param.value) if spec else None
            if error:
                return SetParametersResult(successful=False, reason=f"{param.name}: {error}")
        return SetParametersResult(successful=True)

    def after_set(params: list[Any]) -> None:
        # The returned dict is live: nodes read it per step, so accepted changes apply to the next step.
        values.update({p.name: p.value for p in params if p.name in specs})

    node.add_on_set_parameters_callback(on_set)
    node.add_post_set_parameters_callback(after_set)
    return values


def reason_kind(reason: str) -> str:
    """The kind of a rejection reason: its numbers masked, so JSON errors that differ only in the position
    they name (``line 1 column 5 (char 4)``) or sizes that differ only in the count are one kind."""
    return re.sub(r"\d+", "#", reason)


class NodeHealth:
    """Counts a node's traffic and publishes it as ``diagnostic_msgs/DiagnosticArray`` on /diagnostics.

    The plain-data form is ``deder_msgs_py.schemas.NodeStatus``; this class only counts and converts.
    """

    def __init__(self, node: Any, checkpoint: str, period_s: float, callback_group: Any = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self._node = node
        self.checkpoint = checkpoint  # checkpoint identity: path and manifest hash
        self.served_count = 0
        self.rejected = Counter()  # per topic
        self.dropped = Counter()  # "stale" / "out_of_order" / node-specific kinds
        self.last_latency_ms = 0.0
        self.extra: dict[str, str] = {}  # node-specific values (episode, step, ...)
        self._sources: list[Callable[[], list[tuple[str, str]]]] = []  # read at each report
        self._logged: set[str] = set()
        self._rejected_at_last_publish = 0
        self._lock = threading.Lock()  # callbacks of several groups count concurrently
        self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self._timer = node.create_timer(period_s, self.publish, callback_group=callback_group)

    def add_source(self, source: Callable[[], list[tuple[str, str]]]) -> None:
        """Report the (key, value) pairs ``source()`` returns with every status, such as lane counts."""
        self._sources.append(source)

    def reject(self, topic: str, reason: str) -> None:
        """Count a malformed payload; log each kind of reason once (``reason_kind``) so a bad publisher
        cannot flood the log, however many positions its broken JSON names."""
        key = f"{topic}: {reason_kind(reason)}"
        with self._lock:
            self.rejected[topic] += 1
            first = key not in self._logged and len(self._logged) < MAX_LOGGED_REASONS
            self._logged.add(key)
        if first:
            self._node.get_logger().warning(f"rejected a message on {topic}: {reason} (logged once)")

    def drop(self, kind: str, detail: str = "") -> None:
        """Count a message dropped as ``stale``, ``out_of_order`` or another named kind."""
        with self._lock:
            self.dropped[kind] += 1
        self._node.get_logger().debug(f"dropped {kind} message {detail}")

    def served(self, latency_ms: float) -> None:
        """Count one answered input and remember how long it took."""
        with self._lock:
            self.served_count += 1
            self.last_latency_ms = latency_ms

    def status(self) -> Any:
        """The current counts as a ``NodeStatus``."""
        from deder_msgs_py.schemas import NodeStatus

        with self._lock:
            values = [("dropped_stale", str(self.dropped["stale"])),
                      ("dropped_out_of_order", str(self.dropped["out_of_order"]))]
            values += [(f"dropped[{k}]", str(n)) for k, n in sorted(self.dropped.items())]
            values += [(f"rejected[{k}]", str(n)) for k, n in sorted(self.rejected.items())]
            values += sorted(self.extra.items())
            for source in self._sources:
                values += source()
            return NodeStatus(
                node=self._node.get_name(), served=self.served_count, rejected=sum(self.rejected.values()),
                dropped=sum(self.dropped.values()), last_latency_ms=self.last_latency_ms,
                checkpoint=self.checkpoint, values=values,
            )

    def publish(self) -> None:
        """Publish one DiagnosticStatus for this node; WARN while rejections keep arriving."""
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        st = self.status()
        fresh = st.rejected - self._rejected_at_last_publish
        self._rejected_at_last_publish = st.rejected
        status = DiagnosticStatus()
        status.name = f"deder/{st.node}"
        status.hardware_id = st.checkpoint or "none"
        status.level = DiagnosticStatus.WARN if fresh else DiagnosticStatus.OK
        status.message = f"{fresh} rejected since last report" if fresh else "serving"
        pairs = [("served", str(st.served)), ("rejected", str(st.rejected)), ("dropped", str(st.dropped)),
                 ("last_latency_ms", f"{st.last_latency_ms:.3f}"), ("checkpoint", st.checkpoint)] + st.values
        status.values = [KeyValue(key=k, value=v) for k, v in pairs]
        array = DiagnosticArray()
        array.header.stamp = self._node.get_clock().now().to_msg()
        array.status = [status]
        self._pub.publish(array)


def handoff_executor(threads: int = 4, context: Any = None) -> Any:
    """A ``MultiThreadedExecutor`` that hands work between its threads without busy-looping.

    ``spin()`` (what every node runs on) is a leader/follower loop: ``threads`` threads take turns
    as the leader, the one thread waiting in ``wait_for_ready_callbacks``. A leader that gets a ready
    callback passes the leader role on and runs the callback itself, so a received message is served by
    the thread that woke for it, with no second thread to wake first; callbacks of different groups
    still run in parallel, one per thread, and rclpy's callback-group rules are applied by the usual
    ready-callback machinery. A callback's exception stops the loop and is re-raised by ``spin()``.

    ``spin_once()`` dispatches to the thread pool and waits until the callback has *started*. Jazzy's
    MultiThreadedExecutor instead goes straight back to ``wait_for_ready_callbacks``, which yields the
    submitted, not-yet-started task again, so the spin thread busy-loops on the GIL the worker needs.

    Measured: a guard condition re-triggering itself costs 64 µs per dispatch on rclpy's
    SingleThreadedExecutor, 360 µs on the stock MultiThreadedExecutor, 284 µs dispatched to a pool
    that is waited on, and 129 µs with the leader/follower loop. ``benchmarks/bench_executor.py``
    (3 relay processes) gives the per-leg latency and relay CPU of each.
    """
    import threading

    from rclpy._rclpy_pybind11 import RCLError
    from rclpy.executors import (
        ConditionReachedException,
        ExternalShutdownException,
        MultiThreadedExecutor,
        ShutdownException,
        TimeoutException,
    )

    class HandoffExecutor(MultiThreadedExecutor):
        LEADER_POLL_S = 0.25  # how often a waiting leader checks that the loop is still wanted

        def spin(self) -> None:
            leader, stop, errors = threading.Lock(), threading.Event(), []

            def lead() -> None:
                while not stop.is_set() and self._context.ok() and not self._is_shutdown:
                    with leader:  # one thread at a time waits for work
                        if stop.is_set():
                            return
                        try:
                            handler, _entity, _node = self.wait_for_ready_callbacks(self.LEADER_POLL_S)
                        except (ExternalShutdownException, ShutdownException):
                            stop.set()
                            return
                        except (TimeoutException, ConditionReachedException):
                            continue
                        except RCLError as err:
                            # A SIGINT shuts the context down on rclpy's signal thread; a leader between
                            # its ok() check and the wait then fails to create the wait's timer. That is
                            # the shutdown, not an error (it made a node exit 1 with a traceback). On a
                            # live context it is one, re-raised by spin() whichever thread met it.
                            if self._context.ok():
                                errors.append(err)
                            stop.set()
                            return
                    handler()  # an rclpy Task: it applies the callback group and keeps any exception
                    if handler.done() and handler.exception() is not None:
                        errors.append(handler.exception())
                        stop.set()

            # The followers start inside the try, so a Ctrl-C that lands while they start still stops
            # and joins them: a thread left inside rcl's wait when the interpreter exits aborts the
            # process ("terminate called without an active exception").
            followers: list[threading.Thread] = []
            try:
                for i in range(1, threads):
                    followers.append(threading.Thread(target=lead, name=f"deder-executor-{i}"))
                    followers[-1].start()
                lead()
            finally:
                stop.set()
                for thread in followers:
                    if thread.ident is not None:  # started (a Ctrl-C can land inside start())
                        thread.join()
            if errors:
                raise errors[0]

        def _spin_once_impl(self, timeout_sec: Any = None, wait_condition: Callable[[], bool] = lambda: False) -> None:
            try:
                handler, _entity, _node = self.wait_for_ready_callbacks(timeout_sec, None, wait_condition)
            except (ExternalShutdownException, ShutdownException, TimeoutException, ConditionReachedException):
                return
            started = threading.Event()

            def run() -> None:
                started.set()
                handler()

            self._executor.submit(run)
            self._futures.append(handler)  # the rclpy Task: result() re-raises a callback's exception
            started.wait()
            for future in self._futures[:]:
                if future.done():
                    self._futures.remove(future)
                    future.result()

    return HandoffExecutor(num_threads=threads, context=context)


def run_nodes(factories: Sequence[Callable[[], Any]], args: list[str] | None = None, threads: int = 4) -> int:
    """Build nodes and spin them on one multi-threaded executor (:func:`handoff_executor`, Jazzy entry
    shape); returns the exit code.

    A ``StartupError`` from any factory is logged and gives exit code 1 before anything is served.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=args)
    nodes: list[Any] = []
    code = 0
    try:
        # The executor first: a node logs "ready" at the end of its constructor, and a Ctrl-C that
        # follows at once must find the executor whole, not half built (rclpy then warns from __del__).
        executor = handoff_executor(threads)
        for factory in factories:
            nodes.append(factory())
            executor.add_node(nodes[-1])
        executor.spin()
    except StartupError as err:
        rclpy.logging.get_logger("deder").fatal(f"cannot start: {err}")
        code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            node.destroy_node()
        shutdown_quietly(rclpy.get_default_context())
    return code


def shutdown_quietly(context: Any) -> None:
    """Shut ``context`` down unless rclpy's SIGINT handler already did.

    rclpy's signal handler shuts the context down on its own thread, so a Ctrl-C that lands while
    ``try_shutdown`` runs makes it raise "rcl_shutdown already called"; that is a clean exit, not an error.
    """
    from rclpy._rclpy_pybind11 import RCLError

    try:
        context.try_shutdown()
    except RCLError:
        if context.ok():
            raise


def exit_with(code: int) -> None:
    """Flush and exit now; a separate helper so console_scripts mains stay one line.

    By the time this runs the nodes are destroyed and rclpy is shut down; what is left is the
    interpreter's teardown of torch and transformers, over a second on a busy 2-core machine, which
    pushed a stack's stop past launch's SIGTERM escalation. ``os._exit`` skips it.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


# Managed (lifecycle) nodes: reasoner_node and planner_node are ``rclpy.lifecycle.Node``s. configure
# loads and validates the checkpoint, activate subscribes and serves; see docs/ros.md.

def lifecycle_state(node: Any) -> str:
    """The label of a lifecycle node's current state (``unconfigured``, ``configuring``, ``active``, ...).

    Jazzy's rclpy has no public getter; the state machine it wraps is the one the services report.
    """
    return node._state_machine.current_state[1]


def declare_once(node: Any, specs: dict[str, ParamSpec], values: dict[str, Any]) -> dict[str, Any]:
    """Declare parameters inside a lifecycle transition and validate them: each one is declared the first
    time only (a configure after a cleanup, or after a failed configure, finds it declared and keeps its
    current value), the validating on-set callbacks are registered once, then every value is checked.

    Raises:
        StartupError: a value fails its check (the parameter stays declared, so it can be set and the
            transition retried).
    """
    from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

    known: dict[str, ParamSpec] | None = getattr(node, "_deder_once_specs", None)
    if known is None:
        known = node._deder_once_specs = {}

        def on_set(params: list[Any]) -> Any:
            for param in params:
                spec = known.get(param.name)
                error = spec.check(param.value) if spec else None
                if error:
                    return SetParametersResult(successful=False, reason=f"{param.name}: {error}")
            return SetParametersResult(successful=True)

        def after_set(params: list[Any]) -> None:
            values.update({p.name: p.value for p in params if p.name in known})

        node.add_on_set_parameters_callback(on_set)
        node.add_post_set_parameters_callback(after_set)
    for name, spec in specs.items():
        if node.has_parameter(name):
            values[name] = node.get_parameter(name).value
        else:
            descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
            values[name] = node.declare_parameter(name, spec.default, descriptor).value
        known[name] = spec
    for name, spec in specs.items():
        error = spec.check(values[name])
        if error:
            raise StartupError(f"parameter {name!r}: {error}")
    return values


def report_lifecycle(node: Any, health: NodeHealth, error: Callable[[], str]) -> None:
    """Add the lifecycle state (and why the last configure failed, if it did) to ``node``'s /diagnostics.

    Every report carries ``("state", <label>)`` and, after a failed configure, ``("configure_error",
    <reason>)``. Outside ``active`` the status message names the state instead of "serving", and a failed
    configure is reported at ERROR level, so a manager watching /diagnostics sees why a node is not up.
    """
    health.add_source(lambda: [("state", lifecycle_state(node))]
                      + ([("configure_error", error())] if error() else []))
    health._pub = _LifecycleStatusPublisher(health._pub, node, error)  # NodeHealth builds, this relabels


class _LifecycleStatusPublisher:
    """Stands in for NodeHealth's /diagnostics publisher: the message and level follow the lifecycle state."""

    def __init__(self, publisher: Any, node: Any, error: Callable[[], str]) -> None:
        self._publisher, self._node, self._error = publisher, node, error

    def publish(self, array: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus

        state, reason = lifecycle_state(self._node), self._error()
        if state != "active":
            for status in array.status:
                if reason:
                    status.level, status.message = DiagnosticStatus.ERROR, f"{state}: configure failed: {reason}"
                else:
                    status.message = f"{state}: not serving"
        self._publisher.publish(array)


def autostart(node: Any) -> None:
    """Take ``node`` through configure and activate in place (its ``autostart`` parameter is true), so
    ``ros2 run`` / ``python -m`` serves on its own as an unmanaged node would.

    Raises:
        StartupError: a transition failed; the message is the node's reason (``node.configure_error``),
            which ``run_nodes`` logs as ``cannot start: ...`` before the process exits 1.
    """
    from rclpy.lifecycle import TransitionCallbackReturn

    node._deder_autostarting = True  # the node leaves the one log line to run_nodes
    try:
        for name, trigger in (("configure", node.trigger_configure), ("activate", node.trigger_activate)):
            if trigger() != TransitionCallbackReturn.SUCCESS:
                raise StartupError(getattr(node, "configure_error", "") or f"{name} failed")
    finally:
        node._deder_autostarting = False


def transition_failed(node: Any, transition: str, err: BaseException) -> Any:
    """Record and log (one line) why ``transition`` failed; returns ``TransitionCallbackReturn.FAILURE``.

    The node stays in its previous primary state and keeps running, so a manager can see the failure
    (ChangeState answers ``success: false``; /diagnostics carries the reason). Under :func:`autostart`
    nothing is logged here: the StartupError it raises is the one line.
    """
    from rclpy.lifecycle import TransitionCallbackReturn

    node.configure_error = str(err) if isinstance(err, StartupError) else f"{type(err).__name__}: {err}"
    if not getattr(node, "_deder_autostarting", False):
        node.get_logger().error(f"{transition} failed: {node.configure_error}")
    node.health.publish()  # an immediate report: a manager reads the reason without waiting a period
    return TransitionCallbackReturn.FAILURE


def subscriptions_since(node: Any, before: set[Any]) -> list[Any]:
    """The subscriptions ``node`` created since ``before = set(node.subscriptions)`` was taken."""
    return [sub for sub in node.subscriptions if sub not in before]


def drain_lane(lane: InferenceLane, take: Callable[[], Any], timeout_s: float = 30.0) -> bool:
    """Stop serving: drop the parked input (``take``) and wait until an inference in flight has ended.

    Called after the receiving subscriptions are gone (deactivate), so nothing new is parked; holds the
    lane's group for an instant once it is free, which is when no inference runs. Returns False when an
    inference was still running after ``timeout_s`` (the caller logs it; its result is not published,
    the lifecycle publishers being off by then).
    """
    import time

    take()
    deadline = time.monotonic() + timeout_s
    while not lane.group.beginning_execution(lane.guard):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)  # polls the group's state, bounded by timeout_s
    lane.group.ending_execution(lane.guard)
    take()  # a kick that raced the subscription's destruction
    return True


def boolean(value: Any) -> str | None:
    """Validator: a bool."""
    return None if isinstance(value, bool) else f"expected a bool, got {value!r}"


def log_transition(node: Any, text: str) -> None:
    """Log a transition's info line, except under :func:`autostart`, whose output stays that of an
    unmanaged node (its first line is "ready: ...")."""
    if not getattr(node, "_deder_autostarting", False):
        node.get_logger().info(text)


# One checkpoint load at a time per process: transformers' lazy imports are not thread-safe, and two
# configures run in parallel when a manager drives the nodes of one process (``deder up
# --single-process``) at once ("cannot import name 'GPT2Config' from 'transformers'" otherwise).
CHECKPOINT_LOAD_LOCK = threading.Lock()
