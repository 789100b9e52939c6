"""LLM-Planner as a row of ``deder compare`` (Song et al., 2023; the paper's re-planning language-planner
baseline).

The LM writes the whole remaining plan at once, after a prompt in Song et al.'s form: the instruction, the
allowed actions, then for each of the 4 expert episodes whose tasks are most similar to this one (MiniLM,
``incontext.ExampleBank``) its task, its first observation, the objects it shows and the expert's whole
plan; then this task, the plans completed so far, the current observation and every object the KG has
seen. Beam search (3 beams, at most 40 new tokens, one line); the best beam is split at commas into steps.

The steps are executed one per act(): each is mapped, when it is issued, to an admissible plan (Table A.6
plans over the KG's objects: the same plan up to case and spacing, else the nearest by MiniLM cosine).
It re-plans from the current observation when a step failed (the simulator's ``Nothing happens.``, or an
observation word for word the one before: nothing changed) or the generated plan ran out. A last step cut
off by the token limit (not a plan) is dropped.
"""

from __future__ import annotations

from collections.abc import Sequence

from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import KGConfig
from deder_planner_node.plan_grammar import PLAN_GRAMMAR

from deder_training.compare.incontext import (
    N_EXAMPLES,
    Example,
    ExampleBank,
    InContextPolicy,
    is_plan,
    kg_plans,
    plan_entities,
    translate,
)
from deder_training.compare.lm import MAX_NEW_TOKENS, NUM_BEAMS
from deder_training.compare.zsp import PlannerLM

INSTRUCTION = (
    "Create a high-level plan for completing a household task using the allowed actions and "
    f"visible objects.\nAllowed actions: {', '.join(PLAN_GRAMMAR)}"
)
FAILED = "Nothing happens"  # how the simulator reports a plan it could not execute (sim/observations.py)


def scene_text(observation: str) -> str:
    """An observation without the task statement an episode's first observation ends with."""
    return observation.split("Your task is to:")[0].strip().replace("\n", " ")


def block(task: str, completed: Sequence[str], observation: str, objects: Sequence[str]) -> str:
    """One task's part of the prompt, up to ``Next plans:``."""
    return "\n".join(
        [
            f"Task description: {task}",
            f"Completed plans: {', '.join(completed)}",
            f"Observation: {scene_text(observation)}",
            f"Visible objects are {', '.join(objects)}",
            "Next plans:",
        ]
    )


def split_plan(text: str, plans: Sequence[str], complete: bool) -> list[str]:
    """The generated steps of ``text`` (comma separated); a last step that is no plan is dropped unless
    the generation ``complete``-d (it was cut off by the token limit)."""
    steps = [s.strip() for s in text.split(",") if s.strip()]
    if steps and not complete and len(steps) > 1 and not is_plan(steps[-1], plans):
        steps.pop()
    return steps


class LLMPlannerPolicy(InContextPolicy):
    """The Policy interface (reset / act) of LLM-Planner over an LM, the example bank and the embodied KG."""

    def __init__(
        self,
        lm: PlannerLM,
        bank: ExampleBank,
        kg_config: KGConfig | None = None,
        n_examples: int = N_EXAMPLES,
        num_beams: int = NUM_BEAMS,
    ) -> None:
        super().__init__(lm, bank, kg_config, n_examples, num_beams)
        self._example_objects: dict[int, list[str]] = {}
        self.reset("")

    def reset(self, task_description: str) -> None:
        self.task = task_description
        self.examples: list[Example] = self.bank.nearest(task_description, self.n_examples) if task_description else []
        self.kg.reset(task_description)
        self.completed: list[str] = []
        self.queue: list[str] = []  # the generated steps not issued yet
        self.last_plan: str | None = None
        self.last_observation: str | None = None
        self.replans = 0  # generations of a plan in this episode (the first one included)
        self.failures = 0  # steps that failed and made it re-plan

    def _objects(self, example: Example) -> list[str]:
        """The objects an example's first observation shows, as the KG names them."""
        if id(example) not in self._example_objects:
            kg = EpisodeKG(self.kg_config)
            kg.reset(example.task)
            kg.observe(example.observation, None)
            self._example_objects[id(example)] = plan_entities(kg.entities())
        return self._example_objects[id(example)]

    def prompt(self, observation: str) -> str:
        """The instruction, the examples (most similar last), then this task up to ``Next plans:``."""
        shots = [
            block(e.task, [], e.observation, self._objects(e)) + " " + ", ".join(e.plans)
            for e in reversed(self.examples)
        ]
        now = block(self.task, self.completed, observation, plan_entities(self.kg.entities()))
        return "\n\n".join([INSTRUCTION, *shots, now])

    def replan(self, observation: str, plans: Sequence[str]) -> None:
        """Generate the remaining plan from the current observation into the queue."""
        self.replans += 1
        beams = self.lm.generate(
            self.prompt(observation), max_new_tokens=MAX_NEW_TOKENS, num_beams=self.num_beams, stop=("\n",)
        )
        text = beams[0] if beams else ""
        # A plan that ends in End is complete; otherwise the token limit may have cut its last step.
        complete = text.strip().rstrip(".").endswith("End")
        self.queue = split_plan(text, plans, complete)

    def act(self, observation: str) -> str:
        text = observation.strip()
        self.kg.observe(observation, self.last_plan)
        failed = self.last_plan is not None and (text.startswith(FAILED) or text == self.last_observation)
        if self.last_plan is not None and not failed:
            self.completed.append(self.last_plan)
        self.last_observation = text
        plans = kg_plans(self.kg.entities())
        if failed:
            self.failures += 1
        if failed or not self.queue:
            self.replan(observation, plans)
        self.last_plan = translate(self.queue.pop(0), plans, self.encoder)[0] if self.queue else "End"
        return self.last_plan
