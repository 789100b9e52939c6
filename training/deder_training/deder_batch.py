"""Batched stepping of many DederPolicy episodes: the same stages as ``DederPolicy.act``, with Φ_R run
once over every episode's subgraph (one batched decode) instead of once per episode."""

from __future__ import annotations

import time
from collections.abc import Sequence

from deder_training.deder_policy import (
    DederPolicy,
    StepRecord,
    check_text,
    planning_stage,
    subgraph_stage,
)


def deder_act_batch(policies: Sequence[DederPolicy], observations: Sequence[str]) -> list[str]:
    """``[p.act(o) for p, o in ...]`` with one Φ_R call per distinct reasoner in the batch."""
    groups: dict[int, list[int]] = {}
    for i, p in enumerate(policies):
        groups.setdefault(id(p.reasoner), []).append(i)
    plans: list[str] = [""] * len(policies)
    for members in groups.values():
        done = _act_shared([policies[i] for i in members], [observations[i] for i in members])
        for i, plan in zip(members, done, strict=True):
            plans[i] = plan
    return plans


def _act_shared(policies: Sequence[DederPolicy], observations: Sequence[str]) -> list[str]:
    """One lockstep step of policies that share one Φ_R."""
    reasoner = policies[0].reasoner
    for p in policies:
        if p._kg_fn is None:
            raise RuntimeError("DederPolicy.act() called before reset(task)")
    for o in observations:
        check_text("observation", o)
    t0 = time.perf_counter()
    stages = [subgraph_stage(p._kg_fn, p.task, p.last_plan, o) for p, o in zip(policies, observations, strict=True)]
    t1 = time.perf_counter()
    rationale_sets = reasoner.generate_batch([p.task for p in policies], [kg.subgraph for kg in stages])
    t2 = time.perf_counter()
    plans = []
    for p, kg, rationales in zip(policies, stages, rationale_sets, strict=True):
        plan = planning_stage(p.planner, rationales, set(kg.entities) if p.constrained else None, kg.avoid)
        p.last_plan = plan
        p.last_step = StepRecord(kg.subgraph, rationales, plan, {})
        plans.append(plan)
    t3 = time.perf_counter()
    share = {"kg": (t1 - t0), "reasoner": (t2 - t1), "planner": (t3 - t2)}
    for p in policies:  # batch latencies, amortised per episode
        p.last_step.latency = {k: v / len(policies) for k, v in share.items()}
    return plans


class DederFactory:
    """A policy factory ``(task, seed) -> DederPolicy``, batch-capable for the harness.

    ``models`` maps a training seed to its (Φ_R, Φ_P) pair, so evaluating over seeds means over
    independently trained policies, as the paper reports; with one pair it serves every seed.
    """

    def __init__(self, models: dict[int, tuple], kg_factory, constrained: bool = False) -> None:
        if not models:
            raise ValueError("DederFactory: expected at least one (reasoner, planner) pair")
        self.models, self.kg_factory, self.constrained = dict(models), kg_factory, constrained

    def __call__(self, task, seed: int) -> DederPolicy:
        if seed in self.models:
            reasoner, planner = self.models[seed]
        elif len(self.models) == 1:
            reasoner, planner = next(iter(self.models.values()))
        else:
            raise KeyError(f"DederFactory: no policy trained with seed {seed}; have {sorted(self.models)}")
        return DederPolicy(reasoner, planner, self.kg_factory, self.constrained)

    act_batch = staticmethod(deder_act_batch)
