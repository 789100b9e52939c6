"""The Jazzy entry-point shape of the DeDer nodes: build them, spin them on one :func:`handoff_executor`,
turn a ``StartupError`` into exit code 1, shut down quietly and leave at once, within a bounded time of
the shutdown (:class:`ShutdownWatchdog`)."""

from __future__ import annotations

import faulthandler
import os
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException

from deder_ros_common.executor import handoff_executor

# Seconds from the context's shutdown (SIGINT, SIGTERM) to the process's exit at the latest; under
# ``deder up``'s 10 s grace before it escalates to the next signal.
SHUTDOWN_DEADLINE_S = 6.0


class StartupError(RuntimeError):
    """A node cannot start (bad parameter, missing or mismatched checkpoint); main() exits non-zero."""


class ShutdownWatchdog:
    """Ends the process when its teardown outlives the context's shutdown by ``deadline_s``.

    rclpy's SIGINT and SIGTERM handler shuts the context down, ``spin()`` then joins its threads and
    :func:`run_nodes` destroys the nodes. A callback that never returns keeps that join waiting for
    ever, and a second SIGINT or a SIGTERM only shuts the context down again, so a node asked to stop
    lived on until SIGKILL. The watchdog, a daemon thread that polls the context, writes every thread's
    stack to stderr (what was stuck) and exits with code 0 (the stop was asked for; a node keeps no
    work that a teardown would save). :meth:`finished` disarms it.
    """

    POLL_S = 0.2

    def __init__(self, context: Any, deadline_s: float, exit_process: Callable[[int], None] = os._exit) -> None:
        self.context = context
        self.deadline_s = deadline_s
        self.fired = False
        self._exit = exit_process
        self._finished = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="deder-shutdown-watchdog", daemon=True)

    def start(self) -> ShutdownWatchdog:
        """Start watching; returns self."""
        self._thread.start()
        return self

    def finished(self) -> None:
        """The teardown is done: the watchdog ends without exiting."""
        self._finished.set()

    def _watch(self) -> None:
        while self.context.ok():
            if self._finished.wait(self.POLL_S):
                return
        if self._finished.wait(self.deadline_s):
            return
        self.fired = True
        print(f"[deder] shutdown: the teardown still runs {self.deadline_s:g} s after the context shut down; "
              "exiting now (every thread's stack follows)", file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stdout.flush()
        self._exit(0)


def run_nodes(factories: Sequence[Callable[[], Any]], args: list[str] | None = None, threads: int = 4) -> int:
    """Build nodes and spin them on one multi-threaded executor (:func:`handoff_executor`, Jazzy entry
    shape); returns the exit code.

    A ``StartupError`` from any factory is logged and gives exit code 1 before anything is served. Once
    the context has shut down, the process ends within ``SHUTDOWN_DEADLINE_S`` (:class:`ShutdownWatchdog`).
    """
    rclpy.init(args=args)
    watchdog = ShutdownWatchdog(rclpy.get_default_context(), SHUTDOWN_DEADLINE_S).start()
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
        watchdog.finished()
    return code


def shutdown_quietly(context: Any) -> None:
    """Shut ``context`` down unless rclpy's SIGINT handler already did.

    rclpy's signal handler shuts the context down on its own thread, so a Ctrl-C that lands while
    ``try_shutdown`` runs makes it raise "rcl_shutdown already called"; that is a clean exit, not an error.
    """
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
