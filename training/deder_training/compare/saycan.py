"""SayCan as a row of ``deder compare`` (Ahn et al., 2022, the paper's language-planner baseline): at each
step every Table A.6 plan over the KG's objects is scored by a language model's log-likelihood of it given
the task and the history, times an affordance term read off the embodied KG (what is where, where the
agent is, what it holds); the best-scoring plan is issued.

The LM term is the mean token log-probability (``lm.LocalLM.score``); the affordance is 1 or 0 (a plan the
KG says cannot succeed now is not scored), so the product is taken in log space as a filter. That is the
paper's SayCan, the ``saycan`` row. ``RuledSayCanPolicy`` (the ``saycan-rules`` row, docs/rules.md) scores
instead the plans our agent-side rules leave, as ``rules-only`` chooses among them at random.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from deder_kg_node.affordance import affordable  # noqa: F401 - re-exported: tests and callers import it here
from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import KGConfig
from deder_msgs_py.serving import Serving

from deder_training.evaluation.rules_only import RulesOnlyFactory, RulesOnlyPolicy

HISTORY_STEPS = 6  # the plans and observations of the last steps the prompt shows


class Scorer(Protocol):
    def score(self, prompt: str, continuations: Sequence[str]) -> list[float]: ...


def prompt_text(task: str, history: Sequence[tuple[str, str]], observation: str) -> str:
    """The LM's context: the task, the last steps (plan and what followed), the observation now."""
    lines = ["A household robot plans one step at a time. Plans look like GotoLocation Fridge, "
             "PickupObject Apple CounterTop, PutObject Apple Fridge, CleanObject Apple SinkBasin, End.",
             f"Task: {task}"]
    lines += [f"Step: {plan} -> {seen}" for plan, seen in history[-HISTORY_STEPS:]]
    lines += [f"Now: {observation}", "Next plan:"]
    return "\n".join(lines)


class SayCanPolicy:
    """The Policy interface (reset / act) over an LM scorer and the embodied KG."""

    def __init__(self, scorer: Scorer, kg_config: KGConfig | None = None) -> None:
        self.scorer = scorer
        self.kg = EpisodeKG(kg_config or KGConfig())
        self.task = ""
        self.last_plan: str | None = None
        self.history: list[tuple[str, str]] = []
        self.last_scores: dict[str, float] = {}

    def reset(self, task_description: str) -> None:
        self.task, self.last_plan, self.history = task_description, None, []
        self.kg.reset(task_description)

    def act(self, observation: str) -> str:
        self.kg.observe(observation, self.last_plan)
        if self.last_plan is not None:
            self.history.append((self.last_plan, observation.strip()))
        candidates = self.kg.affordable_plans()
        scores = self.scorer.score(prompt_text(self.task, self.history, observation.strip()), candidates)
        self.last_scores = dict(zip(candidates, scores, strict=True))
        self.last_plan = max(self.last_scores, key=self.last_scores.get) if candidates else "End"
        return self.last_plan


class RuledSayCanPolicy(RulesOnlyPolicy):
    """SayCan's LM score over the plans the rules of ``serving`` leave (rules_only.RulesOnlyPolicy.options),
    End the moment the End check lets it through."""

    def __init__(self, scorer: Scorer, kg_factory, serving: Serving) -> None:
        super().__init__(kg_factory, serving, seed=0)
        self.scorer = scorer
        self.history: list[tuple[str, str]] = []
        self.last_scores: dict[str, float] = {}

    def reset(self, task_description: str) -> None:
        super().reset(task_description)
        self.history = []

    def act(self, observation: str) -> str:
        if self.last_plan is not None:
            self.history.append((self.last_plan, observation.strip()))
        left = self.options(observation)
        if self.ends(left):
            self.last_plan = "End"
            return "End"
        scores = self.scorer.score(prompt_text(self.task, self.history, observation.strip()), left) if left else []
        self.last_scores = dict(zip(left, scores, strict=True))
        self.last_plan = max(self.last_scores, key=self.last_scores.get) if left else "End"
        return self.last_plan


class SayCanFactory:
    """``(task, seed) -> SayCanPolicy`` sharing one LM (loaded once); with ``serving``, a RuledSayCanPolicy
    over the rules it switches on."""

    def __init__(self, scorer: Scorer, kg_config: KGConfig | None = None, serving: Serving | None = None) -> None:
        self.scorer, self.kg_config, self.serving = scorer, kg_config, serving
        self._rules = RulesOnlyFactory(serving, kg_config) if serving is not None else None

    def __call__(self, task, seed: int) -> SayCanPolicy | RuledSayCanPolicy:
        if self._rules is not None:
            return RuledSayCanPolicy(self.scorer, self._rules.kg_factory, self.serving)
        return SayCanPolicy(self.scorer, self.kg_config)
