"""handoff_executor: callback groups in parallel, a callback's error logged while the node goes on and an
exit re-raised, through ``spin_once`` and through the leader/follower ``spin``; shutdown races end the spin
cleanly."""

import threading
import time

import pytest
from rclpy.executors import ExternalShutdownException


def _wait_until(condition, timeout_s: float = 5.0) -> None:
    """Poll while another thread spins."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.01)


class _Groups:
    """Three guard conditions, each in its own group: ``slow`` holds its thread until ``fast`` has run,
    ``broken`` raises. ``order`` records what ran; ``threads`` the thread ``slow`` ran on."""

    def __init__(self, node) -> None:
        from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

        self.order, self.threads, self._release = [], [], threading.Event()
        self.slow = node.create_guard_condition(self._slow, MutuallyExclusiveCallbackGroup())
        self.fast = node.create_guard_condition(self._fast, MutuallyExclusiveCallbackGroup())
        self.broken = node.create_guard_condition(self._broken, MutuallyExclusiveCallbackGroup())
        self.exiting = node.create_guard_condition(self._exit, MutuallyExclusiveCallbackGroup())

    def _slow(self) -> None:
        self.threads.append(threading.current_thread().name)
        self.order.append("slow start")
        self.order.append("slow end" if self._release.wait(5.0) else "slow timed out")

    def _fast(self) -> None:
        self.order.append("fast")
        self._release.set()

    def _broken(self) -> None:
        self.order.append("broken")
        raise ValueError("callback failed")

    def _exit(self) -> None:
        from rclpy.executors import ExternalShutdownException

        raise ExternalShutdownException("shut down")

    def slow_finished(self) -> bool:
        return "slow end" in self.order or "slow timed out" in self.order


def test_handoff_executor_runs_callback_groups_in_parallel_and_survives_errors(node_and_executor, spin_until) -> None:
    """spin_once: a callback blocked in one group does not stop another group's callback (so it stays a
    multi-threaded executor); an exception raised in a callback is logged and the executor goes on
    serving; an exit raised in one reaches the spinning thread."""
    node, executor = node_and_executor
    groups = _Groups(node)
    groups.slow.trigger()
    spin_until(executor, lambda: "slow start" in groups.order)
    groups.fast.trigger()
    spin_until(executor, groups.slow_finished)
    assert groups.order == ["slow start", "fast", "slow end"]

    groups.broken.trigger()
    spin_until(executor, lambda: "broken" in groups.order)
    groups.fast.trigger()
    spin_until(executor, lambda: groups.order.count("fast") == 2)  # still serving
    groups.exiting.trigger()
    with pytest.raises(ExternalShutdownException):
        spin_until(executor, lambda: False, timeout_s=5.0)


def test_handoff_executor_spin_serves_groups_in_parallel_on_the_woken_thread_and_survives_errors(node_and_executor) -> None:
    """spin() (the leader/follower loop the nodes run): a blocked callback in one group does not stop
    another group's; a callback runs on an executor thread, not a pool worker woken for it; an exception
    in a callback is logged and spin() goes on; an exit raised in a callback ends spin() with it."""
    node, executor = node_and_executor
    groups, outcome = _Groups(node), []

    def spin() -> None:
        try:
            executor.spin()
            outcome.append("returned")
        except ExternalShutdownException as err:
            outcome.append(f"exit: {err}")

    spinner = threading.Thread(target=spin, name="spinner")
    spinner.start()
    groups.slow.trigger()
    _wait_until(lambda: "slow start" in groups.order)
    groups.fast.trigger()
    _wait_until(groups.slow_finished)
    assert groups.order == ["slow start", "fast", "slow end"]
    assert groups.threads[0] == "spinner" or groups.threads[0].startswith("deder-executor-")
    groups.broken.trigger()
    _wait_until(lambda: "broken" in groups.order)
    groups.fast.trigger()
    _wait_until(lambda: groups.order.count("fast") == 2)  # the node goes on serving
    assert spinner.is_alive() and outcome == []
    groups.exiting.trigger()
    spinner.join(5.0)
    assert not spinner.is_alive() and outcome == ["exit: shut down"]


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
