"""The typed ROS messages of ``deder_interfaces`` and the pure-Python schemas, converted both ways.

``/deder/kg``, ``/deder/rationales`` and ``/deder/plan_info`` carry ``deder_interfaces/msg/KnowledgeGraph``,
``RationaleSet`` and ``PlanInfo``. The nodes work on the schema dataclasses of :mod:`deder_msgs_py.schemas`
(which keep their JSON codec for old bags and for tools without the interfaces); this module is the one
place the two forms meet. :func:`from_msg` applies the schemas' own checks, so a typed message that is
well-formed for ROS but unusable here (text over the limits, a NaN latency, a step beyond 2**53, a stage
named twice) is refused with :class:`~deder_msgs_py.schemas.PayloadError` exactly as a bad JSON payload is.

Time: a schema's ``stamp`` (wall-clock seconds as a float) is the message's ``header.stamp``; the two agree
to the nanosecond, the resolution of ``builtin_interfaces/Time``. ``deder_interfaces`` is imported
lazily, so the rest of the package stays importable without it.
"""

from __future__ import annotations

import math
from typing import Any

from deder_msgs_py.schemas import KnowledgeGraph, PayloadError, Plan, RationaleSet, validate

# payload kind -> ROS type name, as rosbag2 and ``ros2 topic info`` spell it
MSG_TYPES: dict[str, str] = {
    "kg": "deder_interfaces/msg/KnowledgeGraph",
    "rationales": "deder_interfaces/msg/RationaleSet",
    "plan": "deder_interfaces/msg/PlanInfo",
}
_SCHEMAS: dict[str, type] = {"kg": KnowledgeGraph, "rationales": RationaleSet, "plan": Plan}
_KINDS: dict[str, str] = {"KnowledgeGraph": "kg", "RationaleSet": "rationales", "PlanInfo": "plan"}


def message_class(kind: str) -> type:
    """The generated message class for payload ``kind`` (``kg``, ``rationales`` or ``plan``).

    Raises:
        PayloadError: an unknown kind.
        ImportError: ``deder_interfaces`` is not built (``make setup`` builds it).
    """
    if kind not in MSG_TYPES:
        raise PayloadError(f"no typed message for payload kind {kind!r}; expected one of {sorted(MSG_TYPES)}")
    from deder_interfaces import msg

    return getattr(msg, MSG_TYPES[kind].rsplit("/", 1)[1])


def to_time(stamp: float) -> tuple[int, int]:
    """Wall-clock seconds -> ``(sec, nanosec)`` of a ``builtin_interfaces/Time``."""
    if not math.isfinite(stamp) or stamp < 0:
        raise PayloadError(f"stamp: expected finite seconds >= 0, got {stamp}")
    sec = int(stamp)
    nanosec = round((stamp - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    if sec >= 2**31:
        raise PayloadError(f"stamp: {stamp} s does not fit builtin_interfaces/Time")
    return sec, nanosec


def from_time(sec: int, nanosec: int) -> float:
    """``builtin_interfaces/Time`` -> wall-clock seconds."""
    return sec + nanosec * 1e-9


def _header(msg: Any, stamp: float) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = to_time(stamp)


def _latencies(items: dict[str, float], stage_cls: type) -> list[Any]:
    return [stage_cls(stage=name, ms=float(ms)) for name, ms in items.items()]


def _latency_dict(name: str, items: Any) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        if item.stage in out:
            raise PayloadError(f"field {name!r}: stage {item.stage!r:.64} given twice")
        out[item.stage] = item.ms
    return out


def _texts_of(obj: Any) -> list[str]:
    """Every text an object carries (ROS strings end at a NUL, so none may hold one)."""
    out = [getattr(obj, name) for name in ("task", "plan") if hasattr(obj, name)]
    for name in ("rationales", "queries", "entities", "avoid", "afford"):
        out += getattr(obj, name, [])
    out += [part for triple in getattr(obj, "triples", []) for part in triple]
    out += list(getattr(obj, "latencies_ms", {}))
    return out


def to_msg(obj: Any) -> Any:
    """A validated schema object (``KnowledgeGraph``, ``RationaleSet``, ``Plan``) as its typed message.

    Raises:
        PayloadError: the object fails its schema's checks, or a text holds a NUL character (a ROS
            string would silently end there).
    """
    from deder_interfaces.msg import StageLatency, Triple

    obj = validate(obj)
    if any("\x00" in text for text in _texts_of(obj)):
        raise PayloadError(f"{type(obj).__name__}: a text contains a NUL character, which a ROS string cannot carry")
    if isinstance(obj, KnowledgeGraph):
        msg = message_class("kg")(
            episode=obj.episode, step=obj.step, task=obj.task,
            triples=[Triple(subject=s, relation=r, object=o) for s, r, o in obj.triples],
            total_triples=obj.total_triples, latency_ms=obj.latency_ms,
            entities=list(obj.entities), avoid=list(obj.avoid), afford=list(obj.afford))
    elif isinstance(obj, RationaleSet):
        msg = message_class("rationales")(
            episode=obj.episode, step=obj.step, task=obj.task, queries=list(obj.queries),
            rationales=list(obj.rationales), latency_ms=obj.latency_ms,
            upstream_latencies=_latencies(obj.latencies_ms, StageLatency))
    elif isinstance(obj, Plan):
        msg = message_class("plan")(
            episode=obj.episode, step=obj.step, plan=obj.plan, rationales=list(obj.rationales),
            latencies=_latencies(obj.latencies_ms, StageLatency))
    else:
        raise PayloadError(f"no typed message for {type(obj).__name__}")
    _header(msg, obj.stamp)
    return msg


def kind_of(msg: Any) -> str:
    """The payload kind of a typed message (``kg``, ``rationales``, ``plan``)."""
    # rclpy's generated classes are named after the message; rosbags' carry the full type name.
    full = getattr(type(msg), "__msgtype__", "")
    kind = _KINDS.get(full.rsplit("/", 1)[-1] if full.startswith("deder_interfaces/msg/") else type(msg).__name__)
    if kind is None:
        raise PayloadError(f"not a DeDer typed message: {type(msg).__name__}")
    return kind


def from_msg(msg: Any, kind: str | None = None) -> Any:
    """The schema object of a typed message, checked like a decoded JSON payload.

    ``kind`` (optional) is what the caller expects; a message of another kind is refused. Works on
    rclpy's generated classes and on any object with the same fields (rosbags' deserialised messages).

    Raises:
        PayloadError: the message is of another kind or fails the schema's checks.
    """
    actual = kind_of(msg)
    if kind is not None and actual != kind:
        raise PayloadError(f"message kind {actual!r} does not match expected {kind!r}")
    try:
        stamp = from_time(msg.header.stamp.sec, msg.header.stamp.nanosec)
        if actual == "kg":
            obj: Any = KnowledgeGraph(
                episode=msg.episode, step=msg.step, task=msg.task,
                triples=[(t.subject, t.relation, t.object) for t in msg.triples],
                total_triples=msg.total_triples, stamp=stamp, latency_ms=msg.latency_ms,
                entities=list(msg.entities), avoid=list(msg.avoid),
                afford=list(getattr(msg, "afford", ())))  # bags recorded before the field came
        elif actual == "rationales":
            obj = RationaleSet(
                episode=msg.episode, step=msg.step, task=msg.task, queries=list(msg.queries),
                rationales=list(msg.rationales), stamp=stamp, latency_ms=msg.latency_ms,
                latencies_ms=_latency_dict("upstream_latencies", msg.upstream_latencies))
        else:
            obj = Plan(episode=msg.episode, step=msg.step, plan=msg.plan, rationales=list(msg.rationales),
                       stamp=stamp, latencies_ms=_latency_dict("latencies", msg.latencies))
    except AttributeError as err:
        raise PayloadError(f"{actual!r} message without field {err.name!r}") from None
    return validate(obj)
