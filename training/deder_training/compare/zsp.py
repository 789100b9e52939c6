"""ZSP as a row of ``deder compare`` (Huang et al., 2022, "Language models as zero-shot planners"; the
paper's step-wise language-planner baseline).

At each step the LM continues a prompt of the 4 expert episodes whose tasks are most similar to this one
(``Task: ...`` then ``Step 1: ...`` ... ``End``), then this task and the steps issued so far, by beam search
(3 beams, at most 40 new tokens, one line). Each beam is translated to the nearest admissible plan (Table
A.6 plans over the KG's objects) by all-MiniLM-L6-v2 cosine similarity, and scored

    score = cosine + BETA * mean token log-probability of that plan after the prompt

(Huang et al.'s BETA = 0.3). The best plan is issued; when the best score is under CUTOFF (0.8, theirs
too) the plan is ``End``. As in Huang et al., the LM sees no observation: the plan is open loop, grounded
only by the translation to what the KG has seen.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

from deder_kg_node.graph import KGConfig

from deder_training.compare.incontext import N_EXAMPLES, Example, ExampleBank, InContextPolicy, kg_plans, translate
from deder_training.compare.lm import MAX_NEW_TOKENS, NUM_BEAMS

BETA = 0.3  # weight of the LM's mean token log-probability against the translation's cosine
CUTOFF = 0.8  # a best score under this ends the episode


class PlannerLM(Protocol):
    def score(self, prompt: str, continuations: Sequence[str]) -> list[float]: ...

    def generate(
        self, prompt: str, max_new_tokens: int = ..., num_beams: int = ..., stop: Sequence[str] = ...
    ) -> list[str]: ...


def example_text(example: Example) -> str:
    """One in-context example: the task, then every plan of the expert's episode as a numbered step."""
    return "\n".join([f"Task: {example.task}", *(f"Step {i + 1}: {p}" for i, p in enumerate(example.plans))])


def prompt_text(examples: Sequence[Example], task: str, steps: Sequence[str]) -> str:
    """The examples, most similar last (nearest the query), then this task and its steps so far, ending
    with the next step's number."""
    query = [f"Task: {task}", *(f"Step {i + 1}: {p}" for i, p in enumerate(steps)), f"Step {len(steps) + 1}:"]
    return "\n\n".join([*(example_text(e) for e in reversed(examples)), "\n".join(query)])


class ZSPPolicy(InContextPolicy):
    """The Policy interface (reset / act) of ZSP over an LM, the example bank and the embodied KG."""

    def __init__(
        self,
        lm: PlannerLM,
        bank: ExampleBank,
        kg_config: KGConfig | None = None,
        n_examples: int = N_EXAMPLES,
        num_beams: int = NUM_BEAMS,
    ) -> None:
        super().__init__(lm, bank, kg_config, n_examples, num_beams)
        self.task = ""
        self.examples: list[Example] = []
        self.steps: list[str] = []
        self.last_plan: str | None = None
        self.last_scores: dict[str, float] = {}  # the translated plans of this step and their scores

    def reset(self, task_description: str) -> None:
        self.task, self.steps, self.last_plan, self.last_scores = task_description, [], None, {}
        self.examples = self.bank.nearest(task_description, self.n_examples)
        self.kg.reset(task_description)

    def act(self, observation: str) -> str:
        self.kg.observe(observation, self.last_plan)
        prompt = prompt_text(self.examples, self.task, self.steps)
        plans = kg_plans(self.kg.entities())
        cosine: dict[str, float] = {}
        for text in self.lm.generate(prompt, max_new_tokens=MAX_NEW_TOKENS, num_beams=self.num_beams, stop=("\n",)):
            if text.strip():
                plan, similarity = translate(text, plans, self.encoder)
                cosine[plan] = max(similarity, cosine.get(plan, -1.0))
        candidates = list(cosine)
        logp = self.lm.score(prompt, candidates) if candidates else []
        self.last_scores = {p: cosine[p] + BETA * lp for p, lp in zip(candidates, logp, strict=True)}
        best = max(self.last_scores, key=self.last_scores.get, default=None)
        self.last_plan = best if best is not None and self.last_scores[best] >= CUTOFF else "End"
        self.steps.append(self.last_plan)
        return self.last_plan
