"""entry: a node process asked to stop ends within the shutdown deadline, even when one of its callbacks
never returns (the ShutdownWatchdog); a teardown that finishes disarms the watchdog."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

# A node whose timer callback blocks for ever once entered: spin()'s join of that thread never returns,
# so without the watchdog the process outlives SIGINT and SIGTERM (the hang seen in CI's `deder up` stop).
STUCK_NODE = '''
import sys, threading
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from deder_ros_common import entry

entry.SHUTDOWN_DEADLINE_S = float(sys.argv[1])


def factory():
    node = rclpy.create_node("stuck_node", start_parameter_services=False)
    forever = threading.Event()

    def stuck():
        print("blocked", flush=True)
        forever.wait()

    node.timer = node.create_timer(0.05, stuck, MutuallyExclusiveCallbackGroup())
    return node


entry.exit_with(entry.run_nodes([factory], []))
'''


def test_a_node_stuck_in_a_callback_still_exits_after_sigint(tmp_path: Path) -> None:
    script = tmp_path / "stuck_node.py"
    script.write_text(STUCK_NODE)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(random.randint(101, 200)))
    proc = subprocess.Popen([sys.executable, "-u", str(script), "1.0"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "blocked"  # the callback is entered and will never return
        start = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=30)
        took = time.monotonic() - start
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    stderr = proc.stderr.read()
    assert code == 0, stderr
    assert 1.0 <= took < 20.0
    assert "teardown still runs 1 s after the context shut down" in stderr
    assert "in stuck" in stderr  # the stuck callback's stack is written out


def test_the_watchdog_exits_only_when_the_teardown_outlives_the_deadline(private_context) -> None:
    from deder_ros_common.entry import ShutdownWatchdog

    exits: list[int] = []
    called = threading.Event()

    def fake_exit(code: int) -> None:
        exits.append(code)
        called.set()

    disarmed = ShutdownWatchdog(private_context, 0.3, fake_exit).start()
    fired = ShutdownWatchdog(private_context, 0.3, fake_exit).start()
    time.sleep(0.5)  # both watch a live context: neither may fire
    assert exits == [] and not fired.fired
    private_context.try_shutdown()
    disarmed.finished()  # this one's teardown ends in time
    assert called.wait(10.0)
    assert exits == [0] and fired.fired and not disarmed.fired
    disarmed._thread.join(5.0)
    assert not disarmed._thread.is_alive()
