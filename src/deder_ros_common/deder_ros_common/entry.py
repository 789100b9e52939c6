"""The Jazzy entry-point shape of the DeDer nodes: build them, spin them on one :func:`handoff_executor`,
turn a ``StartupError`` into exit code 1, shut down quietly and leave at once."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException

from deder_ros_common.executor import handoff_executor


class StartupError(RuntimeError):
    """A node cannot start (bad parameter, missing or mismatched checkpoint); main() exits non-zero."""


def run_nodes(factories: Sequence[Callable[[], Any]], args: list[str] | None = None, threads: int = 4) -> int:
    """Build nodes and spin them on one multi-threaded executor (:func:`handoff_executor`, Jazzy entry
    shape); returns the exit code.

    A ``StartupError`` from any factory is logged and gives exit code 1 before anything is served.
    """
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
