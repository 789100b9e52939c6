"""Lockstep evaluation: many episodes advance one step together so a batch-capable policy answers all
their observations with one batched model call per step (the per-episode results are unchanged: each
episode still sees only its own task text and observations)."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

from deder_training.sim.env import AlfredEnv
from deder_training.sim.task import Task

log = logging.getLogger(__name__)
ActBatch = Callable[[Sequence[Any], Sequence[str]], list[str]]


def act_each(policies: Sequence[Any], observations: Sequence[str]) -> list[str]:
    """The unbatched fallback: ``policy.act(observation)`` one by one."""
    return [p.act(o) for p, o in zip(policies, observations, strict=True)]


def run_lockstep(episodes: Sequence[tuple[Any, Task]], max_steps: int, act_batch: ActBatch = act_each,
                 envs: Sequence[AlfredEnv] | None = None,
                 on_step: Callable[[int, str, Any], None] | None = None) -> list[tuple[AlfredEnv, int]]:
    """Play ``(policy, task)`` episodes side by side; returns each episode's final env and error count.

    ``envs``: the episodes' environments when the caller needs them while playing (one per episode, not
    yet reset); by default they are made here. ``on_step(index, plan, step_result)`` is called after each
    plan an episode's simulator executed.

    A batch that raises is retried one policy at a time so a single bad episode is counted as a policy
    error (its plan rejected by the simulator) without failing the others.
    """
    if envs is None:
        envs = [AlfredEnv(task, max_steps=max_steps) for _, task in episodes]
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
        try:
            plans = act_batch(policies, obs)
        except Exception:  # noqa: BLE001 - isolate the failing episode below
            plans = []
            for i, p, o in zip(active, policies, obs, strict=True):
                try:
                    plans.append(act_each([p], [o])[0])
                except Exception as exc:  # noqa: BLE001 - a broken policy must not abort the evaluation
                    if errors[i] == 0:
                        log.warning("policy raised on %s: %s: %s (counted; the plan is rejected)",
                                    episodes[i][1].task_id, type(exc).__name__, exc)
                    errors[i] += 1
                    plans.append(f"<policy error: {type(exc).__name__}>")
        still = []
        for i, plan in zip(active, plans, strict=True):
            result = envs[i].step(plan)
            if on_step is not None:
                on_step(i, plan, result)
            observations[i] = result.observation
            if not result.done:
                still.append(i)
        active = still
    return list(zip(envs, errors, strict=True))
