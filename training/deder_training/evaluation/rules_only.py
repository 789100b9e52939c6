"""``rules-only``: the agent-side rules with no model, the floor every learned row is measured against.

Each step runs the same KG stage as DederPolicy (U and V over deder_kg_node's EpisodeKG: the affordance, the
guard's plans to avoid, what the triples show done, the goal the room fills in), then chooses uniformly, with
a seeded generator, among the plans the rules that are on leave: the KG's affordance (``afford``; off: every
grammatical plan over the KG's objects), narrowed by the goal rules (``goal_afford``: the task itself is the
goal, a human instruction's words grounded with ``goal_words``), without the guard's plans (``guard``).
``End`` when the rules allow it: with ``end_check`` the moment it survives (the KG shows the goal done);
without, End is one choice among the others. No Φ_R: the goal rationale is the task, the sub-goal empty.
"""

from __future__ import annotations

import hashlib
import random

from deder_msgs_py.plans import admissible_plans
from deder_msgs_py.prompts import QUERY_NAMES
from deder_msgs_py.serving import Serving
from deder_task.goal_affordance import goal_afford
from deder_task.goal_templates import GOAL

from deder_training.evaluation.deder_policy import check_text, deder_kg_factory


class RulesOnlyPolicy:
    """The rules' choice with no model (module docstring); seeded per episode."""

    def __init__(self, kg_factory, serving: Serving, seed: int) -> None:
        self.kg_factory, self.serving, self.seed = kg_factory, serving, seed
        self.task = ""
        self.last_plan: str | None = None
        self._kg_fn = None
        self.rng = random.Random(seed)

    @property
    def held_goal(self) -> str:
        """The goal it goes on with (the task, with the room's lamp or receptacle when seen_goal fills it in)."""
        return self.task

    def reset(self, task_description: str) -> None:
        """A fresh KG for ``task_description``; the generator restarts from the seed."""
        self.task = check_text("task description", task_description)
        self.last_plan = None
        self._kg_fn = self.kg_factory()
        self.rng = random.Random(self.seed)

    def options(self, observation: str) -> list[str]:
        """The plans the rules leave for ``observation`` (U and V applied), sorted."""
        if self._kg_fn is None:
            raise RuntimeError("RulesOnlyPolicy.act() called before reset(task)")
        kg = self._kg_fn(self.task, self.last_plan, check_text("observation", observation))
        self.task = kg.task or self.task
        s = self.serving
        base = sorted(kg.afford) if s.afford else admissible_plans(kg.entities)
        rationales = [""] * len(QUERY_NAMES)
        rationales[GOAL] = self.task
        left = goal_afford(base, rationales, kg.achieved, self.task, s.goal_rules()) if s.afford else base
        if s.guard:
            left = [p for p in left if p not in kg.avoid] or left
        return sorted(left)

    def ends(self, left: list[str]) -> bool:
        """Whether the End check lets ``End`` through among ``left`` (then it is issued at once)."""
        return self.serving.end_check and self.serving.afford and "End" in left

    def act(self, observation: str) -> str:
        """A seeded uniform choice among :meth:`options` (``End`` at once when the End check lets it through)."""
        left = self.options(observation)
        if self.ends(left):
            plan = "End"
        else:
            plan = self.rng.choice(left) if left else "End"
        self.last_plan = plan
        return plan


class RulesOnlyFactory:
    """``(task, seed) -> RulesOnlyPolicy`` with the rules of ``serving``; each episode's generator is seeded by
    the evaluation seed and the task id (stable across runs and processes)."""

    def __init__(self, serving: Serving | None = None, kg_config=None) -> None:
        self.serving = serving or Serving()
        self.kg_factory = deder_kg_factory(kg_config, self.serving.search_memory, self.serving.seen_goal)

    def __call__(self, task, seed: int) -> RulesOnlyPolicy:
        digest = hashlib.sha256(f"rules-only/{seed}/{task.task_id}".encode()).digest()
        return RulesOnlyPolicy(self.kg_factory, self.serving, int.from_bytes(digest[:8], "big"))
