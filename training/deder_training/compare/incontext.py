"""What ZSP and LLM-Planner share: in-context examples of similar successful tasks retrieved from the
expert's trajectories (D_exp) by all-MiniLM-L6-v2 similarity of the task description, and the translation
of generated text to the nearest admissible plan (Table A.6 plans over the KG's objects) by the same
encoder's cosine similarity.

The paper's Table "Hyperparameter settings for language planning approaches" retrieves with
paraphrase-MiniLM-L6-v2 (LLM-Planner) and stsb-roberta-large (ZSP); neither ships offline here, so both
rows use the all-MiniLM-L6-v2 the KG retriever already loads (``deder_kg_node.embeddings``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from deder_kg_node.embeddings import Encoder, make_encoder
from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import AGENT, ROOM, KGConfig
from deder_planner_node.plan_grammar import admissible_plans

#: In-context examples per prompt: the paper's "Number of Prompts: 4 (LLM-Planner, ZSP)".
N_EXAMPLES = 4
_SPACES = re.compile(r"\s+")


@dataclass(frozen=True)
class Example:
    """One successful expert episode: its task description, first observation and plans (ending ``End``)."""

    task: str
    observation: str
    plans: tuple[str, ...]


def episodes_of(rows: Iterable[Mapping]) -> list[Example]:
    """The episodes of D_exp rows (``expert.jsonl``), in file order, each with its plans in step order."""
    grouped: dict[tuple, list[Mapping]] = {}
    for row in rows:
        grouped.setdefault((row["task_id"], row["episode"]), []).append(row)
    out = []
    for steps in grouped.values():
        steps = sorted(steps, key=lambda r: r["step"])
        out.append(Example(steps[0]["task"], steps[0]["observation"], tuple(r["plan"] for r in steps)))
    return out


class ExampleBank:
    """The expert's episodes, each task description embedded once; ``nearest(task, k)`` retrieves."""

    def __init__(self, examples: Sequence[Example], encoder: Encoder | str = "minilm") -> None:
        if not examples:
            raise ValueError("ExampleBank: expected the expert's episodes (D_exp), got none")
        self.examples = list(examples)
        self.encoder = make_encoder(encoder) if isinstance(encoder, str) else encoder
        self._matrix = self.encoder.encode([e.task for e in self.examples])  # (n, d) unit rows

    @classmethod
    def from_jsonl(cls, path: str | Path, encoder: Encoder | str = "minilm") -> ExampleBank:
        """The episodes of a run folder's ``expert/expert.jsonl``."""
        with open(path, encoding="utf-8") as lines:
            return cls(episodes_of(json.loads(line) for line in lines if line.strip()), encoder)

    def nearest(self, task: str, k: int = N_EXAMPLES) -> list[Example]:
        """The ``k`` episodes whose task descriptions are most similar to ``task``, most similar first
        (a stable sort: ties keep file order, so a rerun retrieves the same examples)."""
        scores = self._matrix @ self.encoder.encode_one(task)
        return [self.examples[i] for i in np.argsort(-scores, kind="stable")[:k]]


def plan_entities(entities: Iterable[str]) -> list[str]:
    """The KG's object and receptacle names a plan may use (not the agent or the room), sorted."""
    return sorted(set(entities) - {AGENT, ROOM})


def _normal(text: str) -> str:
    return _SPACES.sub(" ", text.strip().strip(".,;")).lower()


def translate(text: str, plans: Sequence[str], encoder: Encoder) -> tuple[str, float]:
    """The admissible plan nearest ``text`` and its cosine similarity. A text that is a plan up to case
    and spacing (the objects named as the KG names them) is that plan, similarity 1, without encoding
    the plans (its own embedding could not be beaten); otherwise the nearest by the encoder's cosine."""
    if not plans:
        raise ValueError("translate: no admissible plans to translate to")
    wanted = _normal(text)
    for plan in plans:
        if _normal(plan) == wanted:
            return plan, 1.0
    if not wanted:
        return plans[0], 0.0
    similarity = encoder.similarity(text.strip(), list(plans))
    best = int(np.argmax(similarity))
    return plans[best], float(similarity[best])


def is_plan(text: str, plans: Sequence[str]) -> bool:
    """Whether ``text`` is one of ``plans`` up to case and spacing."""
    wanted = _normal(text)
    return any(_normal(p) == wanted for p in plans)


def kg_plans(entities: Iterable[str]) -> list[str]:
    """Every Table A.6 plan over the KG's objects (``End`` included)."""
    return admissible_plans(plan_entities(entities))


class InContextPolicy:
    """What ZSP and LLM-Planner share: an LM, the example bank (and its encoder), how many examples a
    prompt shows, the beam width, and the episode's embodied KG."""

    def __init__(self, lm, bank: ExampleBank, kg_config: KGConfig | None, n_examples: int, num_beams: int) -> None:
        self.lm, self.bank, self.n_examples, self.num_beams = lm, bank, n_examples, num_beams
        self.kg_config = kg_config or KGConfig()
        self.encoder: Encoder = bank.encoder
        self.kg = EpisodeKG(self.kg_config)


class BankedFactory:
    """``(task, seed) -> policy_class(lm, bank, kg_config)``: the policies of one language-planner row
    share one LM and one example bank (each loaded once)."""

    def __init__(self, policy_class: type, lm, bank: ExampleBank, kg_config=None) -> None:
        self.policy_class, self.lm, self.bank, self.kg_config = policy_class, lm, bank, kg_config

    def __call__(self, task, seed: int):
        return self.policy_class(self.lm, self.bank, self.kg_config)
