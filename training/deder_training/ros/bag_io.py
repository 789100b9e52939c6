"""Standard rosbag2 bags of DeDer episodes: MCAP storage, metadata version 9, the offered QoS profiles
recorded so ``ros2 bag play`` re-offers them, and each connection's message definition (``ros2msg``) so a
reader needs no project code. Written and read with ``rosbags``.

Two kinds of bag: simulator rollouts (:func:`write_bag`: ``std_msgs/String`` on ``/deder/task``,
``/deder/observation``, ``/deder/reference_plan``) and recordings of the live graph
(``graph_recorder``: also the typed ``/deder/kg``, ``/deder/rationales``, ``/deder/plan_info`` and the plain
``/deder/plan``). :func:`read_payloads` reads either, and older bags whose typed topics were JSON (schema
version 1) in ``std_msgs/String``, into the schema objects of ``deder_msgs_py.schemas``.
"""

from __future__ import annotations

import functools
import importlib.util
import json
from collections import defaultdict
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from deder_msgs_py.schemas import PayloadError
from deder_msgs_py.topics import (
    OBSERVATION_TOPIC,
    PLAN_INFO_TOPIC,
    PLAN_TOPIC,
    TASK_TOPIC,
    TOPICS,
    qos_for,
)
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from deder_msgs_py import schemas, typed

STRING = "std_msgs/msg/String"
REFERENCE_PLAN_TOPIC = "/deder/reference_plan"  # the recording policy's plan, kept off /deder/plan
REFERENCE_PLAN_QOS_AS = "/deder/plan_info"  # a stream of plans: reliable, depth 10
BAG_VERSION = 9
_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
# rosbag2 writes "infinite" durations as its max-int sentinel; 0/0 reads back as "default" in Jazzy.
_INFINITE = QosTime(sec=9223372036, nsec=854775807)
INTERFACES = "deder_interfaces"
SOURCE_MSG_DIR = Path(__file__).resolve().parents[3] / "src" / INTERFACES / "msg"
# Topics whose payload is a schema object: typed messages today, JSON in std_msgs/String in old bags.
SCHEMA_TOPICS = {name: spec.payload for name, spec in TOPICS.items() if spec.payload in typed.MSG_TYPES}
TEXT_TOPICS = (TASK_TOPIC, OBSERVATION_TOPIC, PLAN_TOPIC, REFERENCE_PLAN_TOPIC)


class BagError(ValueError):
    """A bag that cannot be read as a DeDer bag (missing, corrupt, or a topic of an unexpected type)."""


def interface_msg_dir() -> Path:
    """The folder of the ``deder_interfaces`` ``.msg`` files: the installed ``<prefix>/share`` copy next to
    the python package (``<prefix>/lib/pythonX.Y/site-packages/deder_interfaces``), else the source tree.

    Raises:
        FileNotFoundError: neither holds the ``.msg`` files (``make setup`` builds and installs them).
    """
    candidates = []
    spec = importlib.util.find_spec(INTERFACES)  # locates the package without importing it
    for location in (spec.submodule_search_locations or []) if spec else []:
        candidates += [parent / "share" / INTERFACES / "msg" for parent in list(Path(location).parents)[:5]]
    candidates.append(SOURCE_MSG_DIR)
    for folder in candidates:
        if any(folder.glob("*.msg")):
            return folder
    raise FileNotFoundError(f"no {INTERFACES} .msg files next to the installed package or in {SOURCE_MSG_DIR}; "
                            "run `make setup` to build deder_interfaces")


@functools.cache
def deder_typestore() -> Typestore:
    """ROS 2 Jazzy's standard types plus ``deder_interfaces/msg/*`` parsed from their ``.msg`` text, so a
    bag written with it stores each connection's full definition (``ros2msg``) and RIHS01 hash."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(interface_msg_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), f"{INTERFACES}/msg/{path.stem}"))
    store.register(types)
    return store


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
    """One message as stored: its bag timestamp (ns), topic, the String payload."""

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


def episodes_from_messages(messages: Sequence[BagMessage],
                           plan_topic: str = REFERENCE_PLAN_TOPIC) -> list[BagEpisode]:
    """Regroup a message stream into episodes: a task starts one; observations and plans (on
    ``plan_topic``) join the last."""
    episodes: list[BagEpisode] = []
    for msg in messages:
        if msg.topic == TASK_TOPIC:
            episodes.append(BagEpisode(task=msg.text))
        elif episodes and msg.topic == OBSERVATION_TOPIC:
            episodes[-1].observations.append(msg.text)
        elif episodes and msg.topic == plan_topic:
            episodes[-1].reference_plans.append(msg.text)
    return episodes


@dataclass(frozen=True)
class BagPayload:
    """One DeDer message read from a bag: its bag timestamp (ns), topic, and its value: the text of a plain-text
    topic, or a schema object (``KnowledgeGraph``, ``RationaleSet``, ``Plan``) for the typed topics."""

    timestamp_ns: int
    topic: str
    value: Any


def _decoder(topic: str, msgtype: str) -> tuple[str | None, bool]:
    """(schema kind or None for text, whether the connection is legacy JSON) for a DeDer connection.

    Raises:
        BagError: the topic carries a type DeDer never wrote there.
    """
    kind = SCHEMA_TOPICS.get(topic)
    if msgtype == STRING:
        return kind, kind is not None
    if kind is not None and msgtype == typed.MSG_TYPES[kind]:
        return kind, False
    expected = STRING if kind is None else f"{typed.MSG_TYPES[kind]} (or {STRING} with JSON in old bags)"
    raise BagError(f"{topic} carries {msgtype}; expected {expected}")


def read_payloads(path: Path | str, topics: Iterable[str] | None = None) -> dict[str, list[BagPayload]]:
    """Every DeDer message in the bag, per topic in time order, decoded into text or schema objects.

    Typed connections (``deder_interfaces/msg/*``) are deserialised with the definitions stored in the bag
    and converted by ``typed.from_msg``; ``std_msgs/String`` on ``/deder/kg``, ``/deder/rationales`` or
    ``/deder/plan_info`` is a legacy JSON payload, decoded by ``schemas.decode`` (which checks its schema
    ``version``). Topics outside DeDer's (``/rosout``, ``/diagnostics``) are skipped.

    Raises:
        BagError: the bag is missing or unreadable, or a DeDer topic has an unexpected type.
        PayloadError: a message fails its schema's checks (an unknown schema version, say); the message
            names the bag, topic, message number and reason.
    """
    path = Path(path)
    wanted = set(TEXT_TOPICS) | set(SCHEMA_TOPICS) if topics is None else set(topics)
    out: dict[str, list[BagPayload]] = defaultdict(list)
    try:
        # Definitions come from the bag itself; the default store is only for bags that carry none.
        with AnyReader([path], default_typestore=deder_typestore()) as reader:
            connections = [c for c in reader.connections if c.topic in wanted]
            decoders = {c.id: _decoder(c.topic, c.msgtype) for c in connections}
            for conn, timestamp, raw in reader.messages(connections=connections):
                kind, legacy = decoders[conn.id]
                index = len(out[conn.topic])
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                    if kind is None:
                        value: Any = msg.data
                    elif legacy:
                        value = schemas.decode(kind, msg.data)
                    else:
                        value = typed.from_msg(msg, kind)
                except PayloadError as err:
                    raise PayloadError(f"{path}: {conn.topic} message {index} (t={timestamp} ns, {conn.msgtype}): "
                                       f"{err.reason}") from None
                out[conn.topic].append(BagPayload(timestamp, conn.topic, value))
    except FileNotFoundError as err:
        raise BagError(f"{path}: no such bag ({err})") from None
    except AnyReaderError as err:
        raise BagError(f"{path}: cannot read the bag: {err}") from None
    return dict(out)


def _plans_by_tag(episodes: list[BagEpisode], first_task_ns: int, payloads: dict[str, list[BagPayload]]) -> None:
    """Set each episode's reference plans from the recorded ``/deder/plan_info`` by (episode, step) tag.

    kg_node numbers episodes consecutively, one per task, so the k-th recorded task is episode ``e0 + k``,
    ``e0`` being the lowest episode tag recorded after the first task; a step without a plan gets ``""``.
    """
    tags = [m.value.episode for topic in SCHEMA_TOPICS for m in payloads.get(topic, [])
            if m.timestamp_ns >= first_task_ns]
    if not tags:
        return
    base = min(tags)
    plans = {(m.value.episode, m.value.step): m.value.plan for m in payloads.get(PLAN_INFO_TOPIC, [])}
    for k, episode in enumerate(episodes):
        episode.reference_plans = [plans.get((base + k, s), "") for s in range(len(episode.observations))]


def reference_topic(payloads: dict[str, list[BagPayload]]) -> str | None:
    """Where a bag's recorded plans come from: ``/deder/reference_plan`` (simulator rollouts), else the
    recorded stack's ``/deder/plan_info`` (tagged) or ``/deder/plan``; None when the bag has none."""
    return next((t for t in (REFERENCE_PLAN_TOPIC, PLAN_INFO_TOPIC, PLAN_TOPIC) if payloads.get(t)), None)


def read_bag(path: Path | str) -> list[BagEpisode]:
    """The episodes recorded in a bag, with task ids and outcomes from its custom data when present.

    Reference plans: ``/deder/reference_plan`` when the bag has it, else what the recorded stack planned
    (see :func:`reference_topic`).

    Raises:
        BagError, PayloadError: see :func:`read_payloads`.
    """
    payloads = read_payloads(path)
    source = reference_topic(payloads)
    time_ordered = [TASK_TOPIC, OBSERVATION_TOPIC] + ([source] if source in (REFERENCE_PLAN_TOPIC, PLAN_TOPIC) else [])
    stream = sorted((m for topic in time_ordered for m in payloads.get(topic, [])), key=lambda m: m.timestamp_ns)
    messages = [BagMessage(m.timestamp_ns, m.topic, m.value) for m in stream]
    episodes = episodes_from_messages(messages, plan_topic=source or REFERENCE_PLAN_TOPIC)
    if source == PLAN_INFO_TOPIC and episodes:
        _plans_by_tag(episodes, payloads[TASK_TOPIC][0].timestamp_ns, payloads)
    with Reader(Path(path)) as reader:
        custom = reader.storage.metadata.custom or {}
    try:
        summary = json.loads(custom.get("deder/episodes", "[]"))
    except json.JSONDecodeError:
        summary = []
    for episode, info in zip(episodes, summary if isinstance(summary, list) else [], strict=False):
        episode.task_id = str(info.get("task_id", ""))
        episode.won = bool(info.get("won", False))
    return episodes
