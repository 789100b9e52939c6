"""The one episode runner: every rollout in the project (evaluation, the expert's D_exp, aggregation
rounds, recorded bags) plays its episodes here, one step of all of them at a time, so a batch-capable
policy answers all their observations with one batched model call per step. Each episode still sees only
its own task text and observations, so an episode played alone or beside others gives the same plans.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

from deder_training.sim.env import AlfredEnv, StepResult
from deder_training.sim.task import Task

log = logging.getLogger(__name__)
ActBatch = Callable[[Sequence[Any], Sequence[str]], list[str]]
#: ``on_step(index, observation, plan, result)``: after the simulator executed ``plan``, which episode
#: ``index``'s policy chose from ``observation``.
OnStep = Callable[[int, str, str, StepResult], None]


def act_each(policies: Sequence[Any], observations: Sequence[str]) -> list[str]:
    """The unbatched step: ``policy.act(observation)`` one by one."""
    return [p.act(o) for p, o in zip(policies, observations, strict=True)]


def held_goal(policy: Any) -> Any:
    """The goal ``policy`` holds now (its ``held_goal``: a goal-template text or a Goal), or None for a policy
    that does not say (the agent executor then keeps the task description's goal)."""
    return getattr(policy, "held_goal", None)


def _act_alone(policy: Any, observation: str, env: AlfredEnv) -> str:
    """One policy's plan; a policy with ``wants_admissible`` (an LLM scoring the admissible plans, say)
    also gets the simulator's admissible plans of this state."""
    if getattr(policy, "wants_admissible", False):
        return policy.act(observation, admissible=env.admissible_plans())
    return policy.act(observation)


def run_lockstep(episodes: Sequence[tuple[Any, Task]], max_steps: int, act_batch: ActBatch | None = None,
                 envs: Sequence[AlfredEnv] | None = None, on_step: OnStep | None = None,
                 raise_errors: bool = False, executor: str = "agent") -> list[tuple[AlfredEnv, int]]:
    """Play ``(policy, task)`` episodes side by side; returns each episode's final env and error count.

    ``act_batch(policies, observations)``: one batched step of several policies (None: each policy acts
    alone). ``envs``: the episodes' environments when the caller needs them while playing (one per
    episode, not yet reset); by default they are made here with ``executor`` (deder_msgs_py.serving.EXECUTORS:
    the agent executor grounds each plan with the goal its policy holds, ``held_goal``).

    A policy that raises is counted as a policy error and its plan rejected by the simulator, without
    failing the other episodes (a batch that raises is retried one policy at a time to find it);
    ``raise_errors`` lets the exception through instead (the expert writing D_exp must never fail quietly).
    """
    if envs is None:
        envs = [AlfredEnv(task, max_steps=max_steps, executor=executor) for _, task in episodes]
    elif len(envs) != len(episodes):
        raise ValueError(f"run_lockstep: {len(envs)} envs for {len(episodes)} episodes")
    observations = [env.reset() for env in envs]
    for (policy, task), _ in zip(episodes, envs, strict=True):
        policy.reset(task.description)
    errors = [0] * len(episodes)
    active = list(range(len(episodes)))
    while active:
        policies = [episodes[i][0] for i in active]
        obs = [observations[i] for i in active]
        plans = None
        if act_batch is not None:
            try:
                plans = act_batch(policies, obs)
            except Exception:  # noqa: BLE001 - isolate the failing episode below
                if raise_errors:
                    raise
                plans = None
        if plans is None:
            plans = []
            for i, p, o in zip(active, policies, obs, strict=True):
                try:
                    plans.append(_act_alone(p, o, envs[i]))
                except Exception as exc:  # noqa: BLE001 - a broken policy must not abort the others
                    if raise_errors:
                        raise
                    if errors[i] == 0:
                        log.warning("policy raised on %s: %s: %s (counted; the plan is rejected)",
                                    episodes[i][1].task_id, type(exc).__name__, exc)
                    errors[i] += 1
                    plans.append(f"<policy error: {type(exc).__name__}>")
        still = []
        for i, plan in zip(active, plans, strict=True):
            goal = held_goal(episodes[i][0])
            if goal is not None:
                envs[i].hold_goal(goal)
            result = envs[i].step(plan)
            if on_step is not None:
                on_step(i, observations[i], plan, result)
            observations[i] = result.observation
            if not result.done:
                still.append(i)
        active = still
    return list(zip(envs, errors, strict=True))
