"""Topic names, payload kinds and QoS of the DeDer runtime graph, as plain data (docs/ros.md prints them as a table).

The nodes build rclpy QoS profiles from these descriptions (``deder_ros_common.qos.qos_profile``), so
the table below is the single place a topic's name or QoS is decided.
"""

from __future__ import annotations

from dataclasses import dataclass

STRING_TYPE = "std_msgs/msg/String"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"
KG_TYPE = "deder_interfaces/msg/KnowledgeGraph"
RATIONALES_TYPE = "deder_interfaces/msg/RationaleSet"
PLAN_INFO_TYPE = "deder_interfaces/msg/PlanInfo"
START_EPISODE_TYPE = "deder_interfaces/srv/StartEpisode"
REPORT_OUTCOME_TYPE = "deder_interfaces/srv/ReportOutcome"
RUN_TASK_TYPE = "deder_interfaces/action/RunTask"


@dataclass(frozen=True)
class QosSpec:
    """A keep-last QoS profile described without rclpy."""

    depth: int
    """History depth (keep-last)."""
    reliable: bool = True
    """Reliable delivery (else best effort)."""
    transient_local: bool = False
    """Late joiners receive the last ``depth`` samples (latched state)."""

    def __post_init__(self) -> None:
        if not isinstance(self.depth, int) or isinstance(self.depth, bool) or self.depth < 1:
            raise ValueError(f"QosSpec.depth must be an int >= 1, got {self.depth!r}")


@dataclass(frozen=True)
class TopicSpec:
    """One topic: its name, ROS type, payload and QoS."""

    name: str
    msg_type: str
    payload: str
    """``text`` for plain strings, else the schema kind (``kg``, ``rationales``, ``plan``): a typed
    ``deder_interfaces`` message today, JSON in a ``std_msgs/String`` in bags of schema version 1."""
    qos: QosSpec


# Latest-state topics are reliable + transient-local + depth 1 (a late node sees the current task/plan);
# the streams keep a queue so a slow reader does not lose messages.
LATCHED = QosSpec(depth=1, reliable=True, transient_local=True)
STREAM_10 = QosSpec(depth=10, reliable=True)
# Observations may come in bursts (a replayed bag, a fast sensor loop): the reader's queue holds 1,000, so
# the middleware drops none while kg_node catches up; kg_node then folds, refuses or drops each one under a
# named reason on /diagnostics (docs/ros.md, "Observation accounting").
OBSERVATIONS = QosSpec(depth=1000, reliable=True)
LATEST = QosSpec(depth=1, reliable=True)

TASK = TopicSpec("/deder/task", STRING_TYPE, "text", LATCHED)
OBSERVATION = TopicSpec("/deder/observation", STRING_TYPE, "text", OBSERVATIONS)
KG = TopicSpec("/deder/kg", KG_TYPE, "kg", LATEST)
RATIONALES = TopicSpec("/deder/rationales", RATIONALES_TYPE, "rationales", LATEST)
PLAN = TopicSpec("/deder/plan", STRING_TYPE, "text", LATCHED)
PLAN_INFO = TopicSpec("/deder/plan_info", PLAN_INFO_TYPE, "plan", STREAM_10)
DIAGNOSTICS = TopicSpec("/diagnostics", DIAGNOSTICS_TYPE, "diagnostics", QosSpec(depth=10))

TOPICS: dict[str, TopicSpec] = {t.name: t for t in (TASK, OBSERVATION, KG, RATIONALES, PLAN, PLAN_INFO, DIAGNOSTICS)}

TASK_TOPIC = TASK.name
OBSERVATION_TOPIC = OBSERVATION.name
KG_TOPIC = KG.name
RATIONALES_TOPIC = RATIONALES.name
PLAN_TOPIC = PLAN.name
PLAN_INFO_TOPIC = PLAN_INFO.name
DIAGNOSTICS_TOPIC = DIAGNOSTICS.name

# Services and the action, served by kg_node (the owner of the episode counter).
START_EPISODE_SERVICE = "/deder/start_episode"
REPORT_OUTCOME_SERVICE = "/deder/report_outcome"
RUN_TASK_ACTION = "/deder/run_task"


def topic_spec(name: str) -> TopicSpec:
    """The spec of topic ``name``; a namespaced name (``/robot1/deder/kg``) matches by its ``/deder/...`` tail.

    Raises:
        KeyError: not a DeDer topic.
    """
    if name in TOPICS:
        return TOPICS[name]
    for known, spec in TOPICS.items():
        if name.endswith(known) and known != "/diagnostics":
            return spec
    raise KeyError(f"unknown topic {name!r}; known: {sorted(TOPICS)}")


def qos_for(name: str) -> QosSpec:
    """The QoS description of topic ``name`` (see :func:`topic_spec`)."""
    return topic_spec(name).qos
