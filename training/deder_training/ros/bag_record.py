"""``deder bag record``: roll out episodes in the simulator with a policy (the expert by default) and
write them as a standard rosbag2 bag of ``/deder/task``, ``/deder/observation`` and, for reference,
``/deder/reference_plan`` (the recording policy's plans). No ROS graph is needed to record."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from deder_training.ros.bag_io import BagEpisode, write_bag


def rollout(policy: Any, task: Any, max_steps: int) -> BagEpisode:
    """One episode through the one runner (lockstep.run_lockstep): o_0 from reset, then per step
    a_t = policy.act(o_t) executed by the simulator."""
    from deder_training.sim.lockstep import run_lockstep

    episode = BagEpisode(task=task.description, task_id=task.task_id)

    def on_step(_i: int, observation: str, plan: str, result: Any) -> None:
        episode.observations.append(observation)
        episode.reference_plans.append(plan)
        episode.won = bool(result.won)

    run_lockstep([(policy, task)], max_steps, on_step=on_step, raise_errors=True)
    return episode


def record(out: Path | str, tasks: Sequence[Any], policy_factory: Callable[[Any], Any], max_steps: int = 30,
           period_s: float = 0.5, policy_name: str = "expert") -> tuple[Path, list[BagEpisode]]:
    """Roll out every task (``policy_factory(task)`` builds its policy) and write the bag to ``out``."""
    episodes = [rollout(policy_factory(task), task, max_steps) for task in tqdm(tasks, desc="rollouts", unit="ep")]
    return write_bag(out, episodes, period_s=period_s, reference_policy=policy_name), episodes


def expert_policy(task: Any) -> Any:
    """The rule-based expert for ``task`` (the default recording policy)."""
    from deder_training.evaluation.policies import ExpertPolicy

    return ExpertPolicy(task.goal)
