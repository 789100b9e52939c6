"""How planner_node decides one step's plan: the step's KG facts (entities for constrained decoding, the
plans the guard avoids, the afforded plans, the sub-goals the triples show done) and Φ_P's decode under
the node's serving parameters, as the in-process ``DederPolicy`` decodes it."""

from __future__ import annotations

from typing import Any

from deder_msgs_py.rule_registry import GOAL_RULES
from deder_ros_common.serving_params import effective
from deder_task.goal_affordance import goal_afford

from deder_planner_node.kg_facts import StepFacts
from deder_planner_node.node_parameters import KG_WAIT_S


def step_facts(node: Any, episode: int, step: int, guard: bool | None = None) -> StepFacts:
    """(entity set for constrained decoding or None, plans the guard avoids, afforded plans or None,
    sub-goals the KG shows done or None); a KG that never came is waited for once, then counted."""
    constrained = node.params["constrained"]
    # The KG callback runs in another group, so waiting here cannot deadlock.
    guard = node.params["guard"] if guard is None else guard
    facts = node.kg_facts.for_step(episode, step, constrained, guard, KG_WAIT_S)
    if facts is None:
        node.health.drop("unconstrained_no_kg" if constrained else "unguarded_no_kg", f"episode {episode} step {step}")
        return None, [], None, None
    return facts


def decide_plan(node: Any, policy: Any, rset: Any) -> str:
    """Φ_P's plan for the rationale set ``rset`` (deder_msgs_py.schemas.RationaleSet)."""
    params = effective("planner_node", node.params)
    allowed, avoid, afford, achieved = step_facts(node, rset.episode, rset.step, params["guard"])
    rules = frozenset(name for name in GOAL_RULES if params[name])
    afford = goal_afford(afford, rset.rationales, achieved, rset.task, rules) if params["afford"] else None
    return policy.generate(list(rset.rationales), allowed, avoid, num_beams=params["num_beams"],
                           max_new_tokens=params["max_new_tokens"], avoid_futile_repeat=params["guard"],
                           afford=afford)
