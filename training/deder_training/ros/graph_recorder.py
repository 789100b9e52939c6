"""Record the live DeDer graph into a rosbag2 bag, as ``ros2 bag record`` would: raw (serialized CDR)
subscriptions to the DeDer topics, each message written with its send time (the publisher's source
timestamp, which rosbag2 calls send_timestamp; the receive time where the middleware gives none), the
topic's offered QoS and its message definition (``ros2msg``, from the ``deder_interfaces`` ``.msg``
files), so any rosbag2 reader can decode the typed topics without this project's code.

Send times, not receive times: messages of different publishers (kg_node's task announcement, the
player's first observations) can reach the recorder out of the order they were sent in, and a bag's
readers split episodes by time order (``bag_io.read_bag``).

Subscriptions are volatile: the bag holds what was published while it recorded, not a latched task or
plan from before it started (a replay of the bag would otherwise begin with a stale episode).
"""

from __future__ import annotations

import math
import shutil
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from deder_msgs_py.topics import KG, OBSERVATION, PLAN, PLAN_INFO, RATIONALES, TASK, TopicSpec
from rosbags.rosbag2 import StoragePlugin, Writer

from deder_training.ros.bag_io import BAG_VERSION, bag_qos, deder_typestore
from deder_training.ros.graph_client import PrivateNode, wait_until

RECORDED_TOPICS: tuple[TopicSpec, ...] = (TASK, OBSERVATION, KG, RATIONALES, PLAN, PLAN_INFO)
# What the stack itself publishes (kg_node also announces service-started tasks on /deder/task).
STACK_OUTPUTS: tuple[str, ...] = (TASK.name, KG.name, RATIONALES.name, PLAN.name, PLAN_INFO.name)
RECORD_DEPTH = 100  # a recorder must not lose a sample while its executor is busy writing


class RecorderError(ValueError):
    """The graph offers a type the bag cannot describe (another build of ``deder_interfaces``)."""


def _message_class(msg_type: str) -> type:
    """The generated rclpy class of ``pkg/msg/Name``."""
    import importlib

    package, _, name = msg_type.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def message_time(info: dict[str, Any] | None) -> int:
    """The time a received message is written with: its source (send) timestamp from rclpy's message
    info, else now (a middleware that stamps nothing)."""
    source = (info or {}).get("source_timestamp") or 0
    return int(source) if source > 0 else time.time_ns()


class GraphRecorder:
    """A node of its own (private rclpy context, spinning in a thread) writing the DeDer topics to ``out``.

    Use as a context manager, or call :meth:`close`; the bag is complete only once closed.
    """

    def __init__(self, out: Path | str, domain_id: int | None = None, name: str = "deder_bag_recorder",
                 topics: Sequence[TopicSpec] = RECORDED_TOPICS, custom: dict[str, str] | None = None) -> None:
        """Open the bag and subscribe.

        Raises:
            rosbags.rosbag2.WriterError: ``out`` exists (bags are never overwritten).
        """
        self.path = Path(out)
        self.topics = {spec.name: spec for spec in topics}
        self.counts = {topic: 0 for topic in self.topics}
        self._cond = threading.Condition()
        self._closed = False
        store = deder_typestore()
        self.writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        for key, value in {"deder/recorded_from": "live graph", **(custom or {})}.items():
            self.writer.set_custom_data(key, value)
        self.writer.open()
        self.connections = {
            spec.name: self.writer.add_connection(spec.name, spec.msg_type, typestore=store,
                                                  offered_qos_profiles=[bag_qos(spec.name)])
            for spec in self.topics.values()
        }
        try:
            self._private = PrivateNode(name, domain_id)
        except BaseException:
            self.writer.close()
            raise
        self.context, self.node = self._private.context, self._private.node
        try:
            from deder_ros_common.qos import qos_profile, volatile

            self.subscriptions = {}
            for spec in self.topics.values():
                qos = volatile(qos_profile(spec.name))
                qos.depth = max(qos.depth, RECORD_DEPTH)
                self.subscriptions[spec.name] = self.node.create_subscription(
                    _message_class(spec.msg_type), spec.name,
                    lambda data, info, topic=spec.name: self._on_message(topic, data, info), qos, raw=True)
        except BaseException:
            self._private.close()
            self.writer.close()
            raise
        self._private.spin_in_background()

    def _on_message(self, topic: str, data: bytes, info: dict[str, Any] | None = None) -> None:
        stamp = message_time(info)
        with self._cond:
            if self._closed:
                return
            self.writer.write(self.connections[topic], stamp, data)
            self.counts[topic] += 1
            self._cond.notify_all()

    def wait_for_publishers(self, timeout_s: float, minimum: dict[str, int] | None = None,
                            topics: Sequence[str] | None = None) -> None:
        """Wait until each of ``topics`` (default: every recorded one) has its publishers matched
        (``minimum``: topic -> count, else 1), and check that every publisher offers the type hash of the
        definition written into the bag.

        Raises:
            GraphTimeout: a topic had too few publishers in time.
            RecorderError: a publisher's type differs from the installed ``deder_interfaces``.
        """
        minimum = minimum or {}
        for topic in self.subscriptions if topics is None else topics:
            sub, need = self.subscriptions[topic], minimum.get(topic, 1)
            wait_until(lambda s=sub, n=need: s.get_publisher_count() >= n, timeout_s,
                       f"{need} publisher(s) on {topic} for the recorder (is the stack up?)")
        for topic, conn in self.connections.items():
            for info in self.node.get_publishers_info_by_topic(topic):
                offered = str(info.topic_type_hash)
                if offered.startswith("RIHS01_") and offered != conn.digest:
                    raise RecorderError(
                        f"{topic}: node {info.node_name!r} publishes {info.topic_type} with type hash {offered}, "
                        f"but the definition written into the bag hashes to {conn.digest}; rebuild "
                        "deder_interfaces (make setup) so both sides use the same .msg files")

    def wait_for_counts(self, counts: dict[str, int], timeout_s: float) -> bool:
        """Wait until at least ``counts[topic]`` messages of each topic are written; False on timeout."""
        with self._cond:
            return self._cond.wait_for(lambda: all(self.counts[t] >= n for t, n in counts.items()), timeout_s)

    def close(self) -> Path:
        """Stop recording and finish the bag (metadata.yaml); returns its path. Safe to call twice."""
        with self._cond:
            if self._closed:
                return self.path
            self._closed = True  # a message still in flight is dropped from here on
        self._private.close()
        with self._cond:
            self.writer.close()
        return self.path

    def __enter__(self) -> GraphRecorder:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def record_live(out: Path | str, duration_s: float | None = None, domain_id: int | None = None,
                discovery_timeout_s: float = 30.0, on_ready: Callable[[], None] | None = None) -> dict[str, int]:
    """``deder bag record --live``: record the running stack until ``duration_s`` passes or Ctrl-C.

    Recording counts from the moment every stack output (and kg_node's task announcements) has a matched
    publisher; ``on_ready`` is called then. Returns the number of messages written per topic.

    Raises:
        GraphTimeout: a stack topic had no publisher within ``discovery_timeout_s`` (no bag is left behind).
        RecorderError: see :meth:`GraphRecorder.wait_for_publishers`.
    """
    recorder = GraphRecorder(out, domain_id=domain_id)
    try:
        recorder.wait_for_publishers(discovery_timeout_s, topics=STACK_OUTPUTS)
    except BaseException:  # a timeout, a type mismatch, or Ctrl-C before the stack was found
        recorder.close()
        if not any(recorder.counts.values()):
            shutil.rmtree(recorder.path)  # the directory this call created, with nothing in it
        raise
    if on_ready is not None:
        on_ready()
    end = math.inf if duration_s is None else time.monotonic() + duration_s
    try:
        while (left := end - time.monotonic()) > 0:
            time.sleep(min(0.2, left))  # the recording runs on the recorder's thread; this only waits
    except KeyboardInterrupt:
        pass  # Ctrl-C ends the recording
    finally:
        recorder.close()
    return dict(recorder.counts)
