"""planner_node's per-step record, as plain logic (no rclpy): the tagged ``Plan`` of a served rationale set
with the latency of every stage so far (kg, reasoner, the wait for the planner, the planner)."""

from __future__ import annotations

from deder_msgs_py.schemas import Plan, RationaleSet


def waited_ms(rset: RationaleSet, now: float) -> float:
    """How long ``rset`` waited between its stages, in ms: wall time since its observation was stamped,
    less the stages' own latencies (0 when it carries no stamp)."""
    if rset.stamp <= 0:
        return 0.0
    upstream_ms = sum(rset.latencies_ms.values()) + rset.latency_ms
    return max(0.0, (now - rset.stamp) * 1000.0 - upstream_ms)


def plan_record(rset: RationaleSet, plan: str, planner_ms: float, wait_ms: float) -> Plan:
    """The ``/deder/plan_info`` payload of ``plan``, Φ_P's answer to ``rset``."""
    latencies = dict(rset.latencies_ms)
    latencies.update(reasoner=rset.latency_ms, wait_planner=wait_ms, planner=planner_ms)
    return Plan(episode=rset.episode, step=rset.step, plan=plan, rationales=list(rset.rationales),
                stamp=rset.stamp, latencies_ms=latencies)

