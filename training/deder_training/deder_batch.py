"""Batched stepping of many DederPolicy episodes: the same stages as ``DederPolicy.act``, with Φ_R run
once over every episode's subgraph (one batched decode) instead of once per episode."""

from __future__ import annotations

import time
from collections.abc import Sequence

from deder_training.deder_policy import (
    DederPolicy,
    StepRecord,
    planning_stage,
    subgraph_stage,
)


def deder_act_batch(policies: Sequence[DederPolicy], observations: Sequence[str]) -> list[str]:
    """``[p.act(o) for p, o in ...]`` with one Φ_R call for the batch; policies must share Φ_R."""
    if not policies:
        return []
    reasoner = policies[0].reasoner
    if any(p.reasoner is not reasoner for p in policies):
        raise ValueError("deder_act_batch: every policy in a batch must share one ReasoningPolicy")
    for p in policies:
        if p._kg_fn is None:
            raise RuntimeError("DederPolicy.act() called before reset(task)")
    t0 = time.perf_counter()
    stages = [subgraph_stage(p._kg_fn, p.task, p.last_plan, o) for p, o in zip(policies, observations, strict=True)]
    t1 = time.perf_counter()
    rationale_sets = reasoner.generate_batch([p.task for p in policies], [g for g, _ in stages])
    t2 = time.perf_counter()
    plans = []
    for p, (subgraph, entities), rationales in zip(policies, stages, rationale_sets, strict=True):
        plan = planning_stage(p.planner, rationales, entities if p.constrained else None)
        p.last_plan = plan
        p.last_step = StepRecord(subgraph, rationales, plan, {})
        plans.append(plan)
    t3 = time.perf_counter()
    share = {"kg": (t1 - t0), "reasoner": (t2 - t1), "planner": (t3 - t2)}
    for p in policies:  # batch latencies, amortised per episode
        p.last_step.latency = {k: v / len(policies) for k, v in share.items()}
    return plans


class DederFactory:
    """A policy factory ``(task, seed) -> DederPolicy`` over shared models, batch-capable for the harness."""

    def __init__(self, reasoner, planner, kg_factory, constrained: bool = False) -> None:
        self.reasoner, self.planner, self.kg_factory, self.constrained = reasoner, planner, kg_factory, constrained

    def __call__(self, task, seed: int) -> DederPolicy:
        return DederPolicy(self.reasoner, self.planner, self.kg_factory, self.constrained)

    act_batch = staticmethod(deder_act_batch)
