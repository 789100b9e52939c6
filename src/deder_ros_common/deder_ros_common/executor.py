"""``handoff_executor``: the multi-threaded executor every DeDer node spins on, handing work between its
threads without busy-looping."""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable
from typing import Any

from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import (
    ConditionReachedException,
    ExternalShutdownException,
    MultiThreadedExecutor,
    ShutdownException,
    TimeoutException,
)


class HandoffExecutor(MultiThreadedExecutor):
    """A ``MultiThreadedExecutor`` whose ``spin()`` is a leader/follower loop (see :func:`handoff_executor`)."""

    LEADER_POLL_S = 0.25  # how often a waiting leader checks that the loop is still wanted

    def __init__(self, num_threads: int = 4, context: Any = None) -> None:
        super().__init__(num_threads=num_threads, context=context)
        self._threads = num_threads  # spin()'s leader and followers; rclpy keeps no count of its own
        self._told: set[tuple[str, str]] = set()  # (callback, exception type) already logged

    def spin(self) -> None:
        """Serve callbacks on ``num_threads`` threads until shutdown; re-raises an interrupt or exit raised
        in a callback (other exceptions are logged and counted, :meth:`_fatal`)."""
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
                    if self._fatal(handler.exception(), _entity, _node):
                        errors.append(handler.exception())
                        stop.set()

        # The followers start inside the try, so a Ctrl-C that lands while they start still stops
        # and joins them: a thread left inside rcl's wait when the interpreter exits aborts the
        # process ("terminate called without an active exception").
        followers: list[threading.Thread] = []
        try:
            for i in range(1, self._threads):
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
                if future.exception() is not None and not self._fatal(future.exception(), None, None):
                    continue
                future.result()

    def _fatal(self, err: BaseException, entity: Any, node: Any) -> bool:
        """Whether a callback's exception ends the spin: only an interrupt or an exit does. Anything else
        (a request no callback foresaw) is logged, once per callback and exception type, with its
        traceback, and counted on the node's /diagnostics as a rejection on that topic or service; the
        node goes on serving (no client request can end a node)."""
        if isinstance(err, (KeyboardInterrupt, SystemExit, ExternalShutdownException, ShutdownException)):
            return True
        name = getattr(entity, "topic_name", None) or getattr(entity, "srv_name", None) or type(entity).__name__
        health = getattr(node, "health", None)
        if health is not None and hasattr(health, "reject"):
            health.reject(str(name), f"a callback raised {type(err).__name__}: {err}")
        key = (str(name), type(err).__name__)
        if node is not None and key not in self._told:
            self._told.add(key)
            trace = "".join(traceback.format_exception(type(err), err, err.__traceback__))
            node.get_logger().error(f"a callback of {name} raised; the node goes on serving (logged once):\n{trace}")
        return False


def handoff_executor(threads: int = 4, context: Any = None) -> HandoffExecutor:
    """A ``MultiThreadedExecutor`` that hands work between its threads without busy-looping.

    ``spin()`` (what every node runs on) is a leader/follower loop: ``threads`` threads take turns
    as the leader, the one thread waiting in ``wait_for_ready_callbacks``. A leader that gets a ready
    callback passes the leader role on and runs the callback itself, so a received message is served by
    the thread that woke for it, with no second thread to wake first; callbacks of different groups
    still run in parallel, one per thread, and rclpy's callback-group rules are applied by the usual
    ready-callback machinery. A callback's exception is logged (once per callback and type, with its
    traceback) and counted on the node's /diagnostics, and the loop goes on: no client request can end a
    node. Only an interrupt or an exit raised in a callback stops the loop and is re-raised by ``spin()``.

    ``spin_once()`` dispatches to the thread pool and waits until the callback has *started*. Jazzy's
    MultiThreadedExecutor instead goes straight back to ``wait_for_ready_callbacks``, which yields the
    submitted, not-yet-started task again, so the spin thread busy-loops on the GIL the worker needs.

    Measured: a guard condition re-triggering itself costs 64 µs per dispatch on rclpy's
    SingleThreadedExecutor, 360 µs on the stock MultiThreadedExecutor, 284 µs dispatched to a pool
    that is waited on, and 129 µs with the leader/follower loop. ``benchmarks/bench_executor.py``
    (3 relay processes) gives the per-leg latency and relay CPU of each.
    """
    return HandoffExecutor(num_threads=threads, context=context)
