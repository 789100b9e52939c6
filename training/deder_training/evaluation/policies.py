"""The ``Policy`` interface every evaluated agent implements, plus the expert and random baselines.

Learned policies see only text: ``reset(task_description)`` then ``act(observation) -> plan``. A policy
that sets ``wants_admissible = True`` is also handed the environment's admissible type-level plans
(``act(observation, admissible=[...])``); only the random baseline uses that hook.
"""

from __future__ import annotations

import hashlib
import random
from collections.abc import Callable
from typing import Protocol, runtime_checkable

from deder_training.data.expert import RuleExpert
from deder_training.sim.task import Goal, Task


@runtime_checkable
class Policy(Protocol):
    """An agent that maps the task text and each observation to a Table A.6 plan string."""

    def reset(self, task_description: str) -> None:
        """Start a new episode for ``task_description``."""

    def act(self, observation: str) -> str:
        """The plan for the observation just received."""


PolicyFactory = Callable[[Task, int], Policy]  # (task, seed) -> a fresh policy for one episode


class ExpertPolicy:
    """The PDDL-rule expert behind the Policy interface: it knows the PDDL goal, acts on observations."""

    def __init__(self, goal: Goal) -> None:
        self.goal = goal
        self.expert = RuleExpert(goal)

    def reset(self, task_description: str) -> None:
        """Forget everything observed; the goal stays (it is the task's PDDL goal)."""
        self.expert = RuleExpert(self.goal)

    @property
    def held_goal(self) -> Goal:
        """The task's PDDL goal (the expert is the privileged teacher: the agent executor grounds its plans
        with the goal it knows)."""
        return self.goal

    def act(self, observation: str) -> str:
        """The expert's next plan."""
        return self.expert.act(observation)


class RandomPolicy:
    """Uniformly random admissible type-level plan (never ``End``, so episodes run to the step limit)."""

    wants_admissible = True

    def __init__(self, seed: int = 0) -> None:
        self.rng = random.Random(seed)

    def reset(self, task_description: str) -> None:
        """Nothing to forget."""

    def act(self, observation: str, admissible: list[str] | None = None) -> str:
        """A random plan among ``admissible`` (without ``End``); ``End`` when none is given."""
        options = [p for p in (admissible or []) if p != "End"]
        return self.rng.choice(options) if options else "End"


def expert_factory(task: Task, seed: int) -> Policy:
    """A fresh ``ExpertPolicy`` for ``task`` (deterministic: the seed is unused)."""
    return ExpertPolicy(task.goal)


def random_factory(task: Task, seed: int) -> Policy:
    """A ``RandomPolicy`` seeded by the evaluation seed and the task id (stable across runs)."""
    digest = hashlib.sha256(f"{seed}/{task.task_id}".encode()).digest()
    return RandomPolicy(seed=int.from_bytes(digest[:4], "big"))
