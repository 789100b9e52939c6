"""Versioned JSON payloads carried in ``std_msgs/String``: ``KnowledgeGraph``, ``RationaleSet``, ``Plan``
and ``NodeStatus`` (diagnostics), with codecs that reject bad payloads with a precise reason.

Wire form: one compact JSON object ``{"kind": ..., "version": ..., <fields>}``. Decoding never raises
anything but :class:`PayloadError`, whatever the input (checked by property-based tests). The plain-text
payloads (task, observation) are checked by :func:`text_problem`.
"""

from __future__ import annotations

import json
import math
from dataclasses import MISSING, dataclass, field, fields
from typing import Any, ClassVar

SCHEMA_VERSION = 1
MAX_PAYLOAD_BYTES = 256 * 1024  # a step's payload is a few KiB; anything this large is a bug or an attack
MAX_TEXT_CHARS = 4096  # one task, plan, rationale or triple element
MAX_ITEMS = 1024  # triples, rationales or diagnostics values in one payload
MAX_INT = 2**53  # JSON numbers beyond this lose precision in other languages' decoders

Triple = tuple[str, str, str]


class PayloadError(ValueError):
    """A payload that cannot be encoded or decoded; ``reason`` says exactly what was wrong."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def text_problem(text: Any, max_chars: int = MAX_TEXT_CHARS) -> str | None:
    """Why a plain-text payload (task, observation) is unusable, or None when it is fine."""
    if not isinstance(text, str):
        return f"expected text, got {type(text).__name__}"
    if not text.strip():
        return "empty text"
    if len(text) > max_chars:
        return f"{len(text)} characters exceeds the limit of {max_chars}"
    if "\x00" in text:
        return "text contains a NUL character"
    return None


def _text(name: str, value: Any, max_chars: int = MAX_TEXT_CHARS) -> str:
    if not isinstance(value, str):
        raise PayloadError(f"field {name!r}: expected a string, got {type(value).__name__}")
    if len(value) > max_chars:
        raise PayloadError(f"field {name!r}: {len(value)} characters exceeds the limit of {max_chars}")
    return value


def _count(name: str, value: Any) -> int:
    # bool is an int subclass in Python; a JSON true must not pass as step 1.
    if not isinstance(value, int) or isinstance(value, bool):
        raise PayloadError(f"field {name!r}: expected an integer, got {type(value).__name__}")
    if not 0 <= value <= MAX_INT:
        raise PayloadError(f"field {name!r}: expected 0 <= value <= 2**53, got {value}")
    return value


def _seconds(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PayloadError(f"field {name!r}: expected a number, got {type(value).__name__}")
    if not math.isfinite(value) or value < 0:
        raise PayloadError(f"field {name!r}: expected a finite number >= 0, got {value}")
    return float(value)


def _list(name: str, value: Any) -> list[Any]:
    if not isinstance(value, (list, tuple)):
        raise PayloadError(f"field {name!r}: expected a list, got {type(value).__name__}")
    if len(value) > MAX_ITEMS:
        raise PayloadError(f"field {name!r}: {len(value)} items exceeds the limit of {MAX_ITEMS}")
    return list(value)


def _texts(name: str, value: Any) -> list[str]:
    items = _list(name, value)
    for i, v in enumerate(items):  # the item's name is only spelled out for the error (a hot path)
        if not isinstance(v, str) or len(v) > MAX_TEXT_CHARS:
            _text(f"{name}[{i}]", v)
    return items


def _triples(name: str, value: Any) -> list[Triple]:
    out: list[Triple] = []
    for i, item in enumerate(_list(name, value)):
        if not isinstance(item, (list, tuple)) or len(item) != 3:
            raise PayloadError(f"field {name!r}[{i}]: expected [subject, relation, object], got {item!r:.80}")
        if not all(isinstance(v, str) and len(v) <= 512 for v in item):  # names only for the error
            for j, v in enumerate(item):
                _text(f"{name}[{i}][{j}]", v, 512)
        out.append(tuple(item))
    return out


def _latencies(name: str, value: Any) -> dict[str, float]:
    if not isinstance(value, dict):
        raise PayloadError(f"field {name!r}: expected an object of stage -> ms, got {type(value).__name__}")
    if len(value) > 64:
        raise PayloadError(f"field {name!r}: {len(value)} stages exceeds the limit of 64")
    return {_text(f"{name} key", k, 64): _seconds(f"{name}[{k}]", v) for k, v in value.items()}


def _pairs(name: str, value: Any) -> list[tuple[str, str]]:
    out = []
    for i, item in enumerate(_list(name, value)):
        if not isinstance(item, (list, tuple)) or len(item) != 2:
            raise PayloadError(f"field {name!r}[{i}]: expected [key, value], got {item!r:.80}")
        out.append((_text(f"{name}[{i}][0]", item[0], 128), _text(f"{name}[{i}][1]", item[1], 1024)))
    return out


@dataclass
class KnowledgeGraph:
    """``/deder/kg``: the subgraph g retrieved by V for one step, tagged with (episode, step)."""

    KIND: ClassVar[str] = "kg"
    episode: int
    step: int
    triples: list[Triple] = field(default_factory=list)
    task: str = ""
    total_triples: int = 0  # size of the full embodied KG the subgraph came from
    stamp: float = 0.0  # wall-clock seconds (time.time()) when the observation arrived
    latency_ms: float = 0.0  # U + V time for this step
    # Every entity name of the full embodied KG (not only the retrieved subgraph): the objects a
    # constrained plan may name. Optional and additive: a payload without it still decodes (empty).
    entities: list[str] = field(default_factory=list)
    # Plans that made no progress (EpisodeKG.futile: a_{t-1} when it changed nothing, and the plans
    # already issued in this same situation): the planner's no-progress guard skips them. Optional and
    # additive like ``entities``.
    avoid: list[str] = field(default_factory=list)
    # The plans the whole KG affords now (EpisodeKG.affordable_plans): constrained decoding writes only
    # these. Optional and additive; empty means no restriction.
    afford: list[str] = field(default_factory=list)
    version: int = SCHEMA_VERSION

    CHECKS: ClassVar[dict[str, Any]] = {
        "episode": _count, "step": _count, "triples": _triples, "task": _text,
        "total_triples": _count, "stamp": _seconds, "latency_ms": _seconds, "entities": _texts,
        "avoid": _texts, "afford": _texts,
    }


@dataclass
class RationaleSet:
    """``/deder/rationales``: the m rationales Φ_R produced for one step."""

    KIND: ClassVar[str] = "rationales"
    episode: int
    step: int
    rationales: list[str] = field(default_factory=list)
    task: str = ""
    stamp: float = 0.0  # stamp of the originating observation, carried end to end
    latency_ms: float = 0.0  # Φ_R time
    latencies_ms: dict[str, float] = field(default_factory=dict)  # upstream stages (``kg``)
    # The query each rationale answers (prompts.QUERY_NAMES), in order. Optional and additive: a payload
    # without it still decodes (empty = not said).
    queries: list[str] = field(default_factory=list)
    version: int = SCHEMA_VERSION

    CHECKS: ClassVar[dict[str, Any]] = {
        "episode": _count, "step": _count, "rationales": _texts, "task": _text,
        "stamp": _seconds, "latency_ms": _seconds, "latencies_ms": _latencies, "queries": _texts,
    }


@dataclass
class Plan:
    """``/deder/plan_info``: the plan a_t with its rationales and per-stage latencies (kg, reasoner, planner)."""

    KIND: ClassVar[str] = "plan"
    episode: int
    step: int
    plan: str
    rationales: list[str] = field(default_factory=list)
    stamp: float = 0.0
    latencies_ms: dict[str, float] = field(default_factory=dict)
    version: int = SCHEMA_VERSION

    CHECKS: ClassVar[dict[str, Any]] = {
        "episode": _count, "step": _count, "plan": _text, "rationales": _texts,
        "stamp": _seconds, "latencies_ms": _latencies,
    }


@dataclass
class NodeStatus:
    """A node's health as plain data; the node turns it into a ``diagnostic_msgs/DiagnosticStatus``."""

    KIND: ClassVar[str] = "diagnostics"
    node: str
    served: int = 0
    rejected: int = 0
    dropped: int = 0
    last_latency_ms: float = 0.0
    checkpoint: str = ""
    values: list[tuple[str, str]] = field(default_factory=list)  # extra key/values, stable order
    version: int = SCHEMA_VERSION

    CHECKS: ClassVar[dict[str, Any]] = {
        "node": _text, "served": _count, "rejected": _count, "dropped": _count,
        "last_latency_ms": _seconds, "checkpoint": _text, "values": _pairs,
    }


SCHEMAS: dict[str, type] = {cls.KIND: cls for cls in (KnowledgeGraph, RationaleSet, Plan, NodeStatus)}


def _schema(kind: str | type) -> type:
    cls = kind if isinstance(kind, type) else SCHEMAS.get(kind)  # type: ignore[arg-type]
    if cls is None or getattr(cls, "KIND", None) not in SCHEMAS:
        raise PayloadError(f"unknown payload kind {kind!r}; expected one of {sorted(SCHEMAS)}")
    return cls


def _checked(cls: type, data: dict[str, Any]) -> dict[str, Any]:
    """Validate ``data`` field by field (version included); returns the normalised field values."""
    version = data.get("version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise PayloadError(f"field 'version': expected an integer, got {type(version).__name__}")
    if version != SCHEMA_VERSION:
        raise PayloadError(f"unknown schema version {version} for {cls.KIND!r}; this build reads {SCHEMA_VERSION}")
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names - {"kind"})
    if unknown:
        raise PayloadError(f"unexpected field(s) {unknown} in {cls.KIND!r} payload")
    values: dict[str, Any] = {"version": version}
    for f in fields(cls):
        if f.name == "version":
            continue
        if f.name not in data:
            if f.default is MISSING and f.default_factory is MISSING:
                raise PayloadError(f"missing required field {f.name!r} in {cls.KIND!r} payload")
            continue
        values[f.name] = cls.CHECKS[f.name](f.name, data[f.name])
    return values


def _fields_of(obj: Any) -> dict[str, Any]:
    """Shallow field dict (``asdict`` deep-copies every triple, which dominated encode time)."""
    return {f.name: getattr(obj, f.name) for f in fields(obj)}


def validate(obj: Any) -> Any:
    """Check a schema object's fields; returns a validated copy or raises :class:`PayloadError`."""
    cls = _schema(type(obj))
    return cls(**_checked(cls, _fields_of(obj)))


def encode(obj: Any) -> str:
    """Compact JSON for ``std_msgs/String.data``; raises :class:`PayloadError` for an invalid object."""
    cls = _schema(type(obj))
    payload = {"kind": cls.KIND, **_checked(cls, _fields_of(obj))}
    text = json.dumps(payload, separators=(",", ":"), ensure_ascii=False, allow_nan=False)
    if len(text.encode("utf-8")) > MAX_PAYLOAD_BYTES:
        raise PayloadError(f"encoded {cls.KIND!r} payload is {len(text)} bytes, over {MAX_PAYLOAD_BYTES}")
    return text


def _reject_constant(name: str) -> Any:
    raise PayloadError(f"non-finite number {name} is not valid JSON")


def decode(kind: str | type, text: Any) -> Any:
    """Parse and validate a payload of ``kind`` (name or class); any problem raises :class:`PayloadError`."""
    cls = _schema(kind)
    if isinstance(text, (bytes, bytearray)):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as err:
            raise PayloadError(f"payload is not UTF-8: {err.reason} at byte {err.start}") from None
    if not isinstance(text, str):
        raise PayloadError(f"payload must be a JSON string, got {type(text).__name__}")
    if len(text) > MAX_PAYLOAD_BYTES:  # chars <= bytes, so this check is conservative and O(1)
        raise PayloadError(f"payload of {len(text)} characters is oversized (limit {MAX_PAYLOAD_BYTES} bytes)")
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except PayloadError:
        raise
    except (ValueError, RecursionError) as err:
        raise PayloadError(f"payload is not valid JSON: {str(err)[:120]}") from None
    if not isinstance(data, dict):
        raise PayloadError(f"payload must be a JSON object, got {type(data).__name__}")
    if data.get("kind") != cls.KIND:
        raise PayloadError(f"payload kind {data.get('kind')!r:.40} does not match expected {cls.KIND!r}")
    return cls(**_checked(cls, data))
