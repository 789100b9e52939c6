"""Standard rosbag2 bags of DeDer episodes: MCAP storage, metadata version 9, std_msgs/String, with the
offered QoS profiles recorded so ``ros2 bag play`` re-offers them. Written and read with ``rosbags``."""

from __future__ import annotations

import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from deder_msgs_py.topics import OBSERVATION_TOPIC, TASK_TOPIC, qos_for

STRING = "std_msgs/msg/String"
REFERENCE_PLAN_TOPIC = "/deder/reference_plan"  # the recording policy's plan, kept off /deder/plan
REFERENCE_PLAN_QOS_AS = "/deder/plan_info"  # a stream of plans: reliable, depth 10
BAG_VERSION = 9
_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
# rosbag2 writes "infinite" durations as its max-int sentinel; 0/0 reads back as "default" in Jazzy.
_INFINITE = QosTime(sec=9223372036, nsec=854775807)


@dataclass
class BagEpisode:
    """One recorded episode: the task h, the observations o_0.., the reference plans a_0.. and the outcome."""

    task: str
    observations: list[str] = field(default_factory=list)
    reference_plans: list[str] = field(default_factory=list)
    task_id: str = ""
    won: bool = False


@dataclass(frozen=True)
class BagMessage:
    """One message as stored: receive time (ns), topic, the String payload."""

    timestamp_ns: int
    topic: str
    text: str


def bag_qos(topic: str) -> Qos:
    """The offered QoS of a DeDer topic in rosbags' terms (recorded into metadata.yaml)."""
    spec = qos_for(REFERENCE_PLAN_QOS_AS if topic == REFERENCE_PLAN_TOPIC else topic)
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=spec.depth,
        reliability=QosReliability.RELIABLE if spec.reliable else QosReliability.BEST_EFFORT,
        durability=QosDurability.TRANSIENT_LOCAL if spec.transient_local else QosDurability.VOLATILE,
        deadline=_INFINITE,
        lifespan=_INFINITE,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_INFINITE,
        avoid_ros_namespace_conventions=False,
    )


def encode_string(text: str) -> bytes:
    """CDR bytes of a std_msgs/String."""
    msg = _TYPESTORE.types[STRING](data=text)
    return bytes(_TYPESTORE.serialize_cdr(msg, STRING))


def decode_string(data: bytes | memoryview) -> str:
    """The text of a CDR std_msgs/String."""
    return _TYPESTORE.deserialize_cdr(bytes(data), STRING).data


def write_bag(
    path: Path | str,
    episodes: Sequence[BagEpisode],
    period_s: float = 0.5,
    start_ns: int = 1_700_000_000_000_000_000,
    reference_policy: str = "expert",
) -> Path:
    """Write episodes as a bag: per step the observation, then half a period later the reference plan.

    Raises:
        rosbags.rosbag2.WriterError: the target exists (bags are never overwritten).
    """
    if period_s <= 0:
        raise ValueError(f"period_s: expected > 0 seconds, got {period_s}")
    path = Path(path)
    period = int(period_s * 1e9)
    writer = Writer(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    writer.set_custom_data("deder/reference_policy", reference_policy)
    summary = [{"task_id": e.task_id, "steps": len(e.observations), "won": e.won} for e in episodes]
    writer.set_custom_data("deder/episodes", json.dumps(summary))
    with writer:
        conns = {
            topic: writer.add_connection(topic, STRING, typestore=_TYPESTORE, offered_qos_profiles=[bag_qos(topic)])
            for topic in (TASK_TOPIC, OBSERVATION_TOPIC, REFERENCE_PLAN_TOPIC)
        }
        t = start_ns
        for episode in episodes:
            writer.write(conns[TASK_TOPIC], t, encode_string(episode.task))
            t += period // 10  # the task lands before the first observation
            for i, obs in enumerate(episode.observations):
                writer.write(conns[OBSERVATION_TOPIC], t, encode_string(obs))
                if i < len(episode.reference_plans):
                    writer.write(conns[REFERENCE_PLAN_TOPIC], t + period // 2, encode_string(episode.reference_plans[i]))
                t += period
    return path


def read_messages(path: Path | str) -> Iterator[BagMessage]:
    """Every String message in the bag in time order (any rosbag2 bag with these topics)."""
    with Reader(Path(path)) as reader:
        connections = [c for c in reader.connections if c.msgtype == STRING]
        for conn, timestamp, raw in reader.messages(connections=connections):
            yield BagMessage(timestamp, conn.topic, decode_string(raw))


def episodes_from_messages(messages: Sequence[BagMessage]) -> list[BagEpisode]:
    """Regroup a message stream into episodes: a task starts one; observations and plans join the last."""
    episodes: list[BagEpisode] = []
    for msg in messages:
        if msg.topic == TASK_TOPIC:
            episodes.append(BagEpisode(task=msg.text))
        elif episodes and msg.topic == OBSERVATION_TOPIC:
            episodes[-1].observations.append(msg.text)
        elif episodes and msg.topic == REFERENCE_PLAN_TOPIC:
            episodes[-1].reference_plans.append(msg.text)
    return episodes


def read_bag(path: Path | str) -> list[BagEpisode]:
    """The episodes recorded in a bag, with task ids and outcomes from its custom data when present."""
    messages = list(read_messages(path))
    episodes = episodes_from_messages(messages)
    with Reader(Path(path)) as reader:
        custom = reader.storage.metadata.custom or {}
    try:
        summary = json.loads(custom.get("deder/episodes", "[]"))
    except json.JSONDecodeError:
        summary = []
    for episode, info in zip(episodes, summary if isinstance(summary, list) else []):
        episode.task_id = str(info.get("task_id", ""))
        episode.won = bool(info.get("won", False))
    return episodes
