"""The node glue: the (episode, step) gate, the latest-input slot, payload checks, the executor."""

import random
import threading
import time

import pytest
from deder_msgs_py.ros_glue import (
    InferenceLane,
    LatestSlot,
    StepGate,
    device_name,
    handoff_executor,
    positive_float,
    positive_int,
    shutdown_quietly,
    text_problem,
)

from deder_training.ros.graph import ros_env


def test_step_gate_classifies_stale_and_out_of_order() -> None:
    gate = StepGate()
    assert gate.check(0, 0) is None
    assert gate.check(0, 1) is None
    assert gate.check(0, 1) == "out_of_order"  # duplicate
    assert gate.check(0, 0) == "out_of_order"  # late
    assert gate.check(1, 0) is None  # a new episode restarts the steps
    assert gate.check(0, 5) == "stale"


def test_latest_slot_supersedes_unserved_input() -> None:
    slot = LatestSlot()
    assert slot.offer(0, 0, "a") is None
    assert slot.offer(0, 1, "b") == "stale"  # "a" was never taken
    assert slot.take() == "b"
    assert slot.take() is None
    assert slot.offer(0, 1, "again") == "out_of_order"
    assert slot.offer(0, 2, "c") is None
    assert slot.take() == "c"


def test_text_problem_reasons() -> None:
    assert text_problem("You arrive at loc 3.", 100) is None
    assert text_problem("   ", 100) == "empty text"
    assert "exceeds" in text_problem("x" * 101, 100)
    assert "NUL" in text_problem("a\x00b", 100)
    assert "expected text" in text_problem(3, 100)


def test_validators() -> None:
    assert positive_int(3) is None and positive_int(0) and positive_int(True) and positive_int(2.0)
    assert positive_float(0.5) is None and positive_float(0) and positive_float("1")
    assert device_name("cpu") is None and device_name("cuda:1") is None and device_name("gpu")


def _spin_until(executor, condition, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not reached"
        executor.spin_once(timeout_sec=0.1)


def _wait_until(condition, timeout_s: float = 5.0) -> None:
    """Poll while another thread spins."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.01)


@pytest.fixture
def node_and_executor(monkeypatch):
    """A node without parameter services on a private context and a 3-thread handoff_executor."""
    import rclpy

    for key, value in ros_env(random.randint(101, 200)).items():
        monkeypatch.setenv(key, value)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("glue_test", context=context, start_parameter_services=False)
        executor = handoff_executor(3, context=context)
        executor.add_node(node)
        yield node, executor
        executor.shutdown()
        node.destroy_node()
    finally:
        shutdown_quietly(context)


class _Groups:
    """Three guard conditions, each in its own group: ``slow`` holds its thread until ``fast`` has run,
    ``broken`` raises. ``order`` records what ran; ``threads`` the thread ``slow`` ran on."""

    def __init__(self, node) -> None:
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

        self.order, self.threads, self._release = [], [], threading.Event()
        self.slow = node.create_guard_condition(self._slow, MutuallyExclusiveCallbackGroup())
        self.fast = node.create_guard_condition(self._fast, MutuallyExclusiveCallbackGroup())
        self.broken = node.create_guard_condition(self._broken, MutuallyExclusiveCallbackGroup())

    def _slow(self) -> None:
        self.threads.append(threading.current_thread().name)
        self.order.append("slow start")
        self.order.append("slow end" if self._release.wait(5.0) else "slow timed out")

    def _fast(self) -> None:
        self.order.append("fast")
        self._release.set()

    def _broken(self) -> None:
        raise ValueError("callback failed")

    def slow_finished(self) -> bool:
        return "slow end" in self.order or "slow timed out" in self.order


def test_handoff_executor_runs_callback_groups_in_parallel_and_reraises(node_and_executor) -> None:
    """spin_once: a callback blocked in one group does not stop another group's callback (so it stays a
    multi-threaded executor), and an exception raised in a callback reaches the spinning thread."""
    node, executor = node_and_executor
    groups = _Groups(node)
    groups.slow.trigger()
    _spin_until(executor, lambda: "slow start" in groups.order)
    groups.fast.trigger()
    _spin_until(executor, groups.slow_finished)
    assert groups.order == ["slow start", "fast", "slow end"]

    groups.broken.trigger()
    with pytest.raises(ValueError, match="callback failed"):
        _spin_until(executor, lambda: False, timeout_s=5.0)


def test_handoff_executor_spin_serves_groups_in_parallel_on_the_woken_thread_and_reraises(node_and_executor) -> None:
    """spin() (the leader/follower loop the nodes run): a blocked callback in one group does not stop
    another group's; a callback runs on an executor thread, not a pool worker woken for it; an exception
    in a callback ends spin() with that exception."""
    node, executor = node_and_executor
    groups, outcome = _Groups(node), []

    def spin() -> None:
        try:
            executor.spin()
            outcome.append("returned")
        except ValueError as err:
            outcome.append(str(err))

    spinner = threading.Thread(target=spin, name="spinner")
    spinner.start()
    groups.slow.trigger()
    _wait_until(lambda: "slow start" in groups.order)
    groups.fast.trigger()
    _wait_until(groups.slow_finished)
    assert groups.order == ["slow start", "fast", "slow end"]
    assert groups.threads[0] == "spinner" or groups.threads[0].startswith("deder-executor-")
    groups.broken.trigger()
    spinner.join(5.0)
    assert not spinner.is_alive() and outcome == ["callback failed"]


def test_handoff_executor_spin_interrupted_while_its_threads_start_joins_them(node_and_executor, monkeypatch) -> None:
    """A Ctrl-C that lands while spin() starts its follower threads still stops and joins the ones that
    started: a thread left in rcl's wait at interpreter exit aborts the process (the kg_node SIGINT flake)."""
    _node, executor = node_and_executor
    start, started = threading.Thread.start, []

    def start_then_interrupt(thread) -> None:
        start(thread)
        if thread.name.startswith("deder-executor-"):
            started.append(thread)
            if len(started) == 2:
                raise KeyboardInterrupt  # as a SIGINT handled on the main thread inside start()

    monkeypatch.setattr(threading.Thread, "start", start_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        executor.spin()
    assert len(started) == 2 and not any(thread.is_alive() for thread in started)



def test_handoff_executor_spin_ends_cleanly_when_the_context_dies_inside_a_wait(node_and_executor, monkeypatch) -> None:
    """rclpy's SIGINT handler shuts the context down on its own thread; a leader that passed its ok()
    check then gets RCLError creating the wait's timer. spin() must return (it made kg_node exit 1 with
    a traceback in CI), while the same error on a live context still propagates."""
    import rclpy
    from rclpy._rclpy_pybind11 import RCLError

    node, executor = node_and_executor
    calls = []

    def dies(*_args, **_kwargs):
        calls.append(1)
        executor._context.try_shutdown()  # what the signal handler does, between ok() and the wait
        raise RCLError("failed to create timer: the given context is not valid")

    monkeypatch.setattr(executor, "wait_for_ready_callbacks", dies)
    executor.spin()  # returns; no exception
    assert calls and not executor._context.ok()
    assert rclpy.ok(context=executor._context) is False


def test_handoff_executor_spin_still_raises_rcl_errors_on_a_live_context(node_and_executor, monkeypatch) -> None:
    from rclpy._rclpy_pybind11 import RCLError

    _node, executor = node_and_executor

    def broken(*_args, **_kwargs):
        raise RCLError("something else")

    monkeypatch.setattr(executor, "wait_for_ready_callbacks", broken)
    with pytest.raises(RCLError, match="something else"):
        executor.spin()

def test_inference_lane_runs_inline_when_idle_and_defers_when_busy(node_and_executor) -> None:
    """kick() runs the inference on the calling thread when the lane's group is free; a kick while it
    runs leaves the newest input to the executor, which serves it once the group frees; never two at once."""
    node, executor = node_and_executor
    slot, served, threads = LatestSlot(), [], []
    busy, release, running = threading.Event(), threading.Event(), threading.Lock()

    def infer() -> None:
        assert running.acquire(blocking=False), "two inferences at once"
        try:
            item = slot.take()
            if item is None:
                return
            threads.append(threading.current_thread().name)
            if item == "slow":
                busy.set()
                assert release.wait(5.0)
            served.append(item)
        finally:
            running.release()

    lane = InferenceLane(node, infer, slot.pending)
    slot.offer(0, 0, "first")
    lane.kick()  # idle: served before kick() returns, on this thread
    assert served == ["first"] and threads == [threading.current_thread().name] and lane.inline == 1

    slot.offer(0, 1, "slow")
    worker = threading.Thread(target=lane.kick, name="receipt")
    worker.start()
    assert busy.wait(5.0)
    slot.offer(0, 2, "newer")
    lane.kick()  # busy: handed to the executor
    assert lane.dispatched == 1 and served == ["first"]
    release.set()
    worker.join(5.0)
    _spin_until(executor, lambda: served == ["first", "slow", "newer"])
    assert threads[-1] != threading.current_thread().name and threads[-1] != "receipt"  # an executor worker
    assert dict(lane.counts()) == {"lane_inline": "2", "lane_dispatched": "1"}


def test_malformed_input_is_logged_once_per_kind_of_error() -> None:
    """JSON error texts carry positions; 200 broken payloads of two kinds give two log lines, all counted."""
    import json

    from deder_msgs_py.ros_glue import NodeHealth, reason_kind

    class _Logger:
        def __init__(self) -> None:
            self.lines: list[str] = []

        def warning(self, text: str) -> None:
            self.lines.append(text)

    class _Node:  # the two rclpy calls NodeHealth makes, and its logger
        logger = _Logger()

        def create_publisher(self, *args, **kwargs):
            return None

        def create_timer(self, *args, **kwargs):
            return None

        def get_logger(self):
            return self.logger

    node = _Node()
    health = NodeHealth(node, "ckpt", 1.0)
    for i in range(100):
        try:
            json.loads("{" + " " * i + "oops")
        except json.JSONDecodeError as err:
            health.reject("/deder/kg", f"invalid JSON ({err})")
        health.reject("/deder/observation", f"{5000 + i} characters exceeds the limit of 4096")
    assert health.rejected == {"/deder/kg": 100, "/deder/observation": 100}
    assert len(node.logger.lines) == 2, node.logger.lines
    assert reason_kind("line 1 column 5 (char 4)") == reason_kind("line 3 column 17 (char 40)")
