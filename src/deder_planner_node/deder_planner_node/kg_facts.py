"""The KG facts planner_node keeps for Φ_P, by (episode, step): the entity names a step's plan may use
and the plans the KG affords (constrained decoding), the sub-goals the retrieved triples show done (End's
affordance, ``deder_task.goal_affordance``), and the plans the no-progress guard avoids. Plain logic, no rclpy.

kg_node publishes a step's KG before the reasoner even starts on it, so the facts normally wait here for
the step's rationales; a short wait covers a slow hop.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

from deder_msgs_py.prompts import subgraph_entities
from deder_msgs_py.schemas import KnowledgeGraph
from deder_task.end_checks import achieved_subgoals

KG_FACTS_CACHE = 64  # steps of KG facts (entity set, avoided plans, afforded plans) kept for Φ_P

# (entity names, plans to avoid, plans afforded ([] = any), sub-goals shown done (None = End unchecked))
StepFacts = tuple[set[str], list[str], list[str], frozenset[str] | None]


class KgFacts:
    """The facts of the last ``capacity`` steps; ``add`` (KG callback) and ``wait`` (inference) run in
    different callback groups, hence the condition."""

    def __init__(self, capacity: int = KG_FACTS_CACHE) -> None:
        self.capacity = capacity
        self._facts: OrderedDict[tuple[int, int], StepFacts] = OrderedDict()
        self._cond = threading.Condition()

    def __len__(self) -> int:
        return len(self._facts)

    def add(self, episode: int, step: int, entities: set[str], avoid: list[str], afford: list[str] = (),
            achieved: frozenset[str] | None = None) -> None:
        """Remember one step's facts (the oldest step goes beyond ``capacity``) and wake a waiting step."""
        with self._cond:
            self._facts[(episode, step)] = (entities, avoid, list(afford), achieved)
            while len(self._facts) > self.capacity:
                self._facts.popitem(last=False)
            self._cond.notify_all()

    def add_kg(self, kg: KnowledgeGraph) -> None:
        """Remember the facts of one KG: the entity names of the whole KG (``entities``), or, from a
        publisher that does not send them, the subjects and objects of the retrieved triples; End is
        checked only where the KG also says what it affords."""
        self.add(kg.episode, kg.step, set(kg.entities) or subgraph_entities(kg.triples), list(kg.avoid),
                 list(kg.afford), achieved_subgoals(kg.triples) if kg.afford else None)

    def for_step(self, episode: int, step: int, constrained: bool, guarded: bool,
                 timeout_s: float) -> StepFacts | None:
        """(entity set for constrained decoding or None, plans the guard avoids, plans the KG affords for
        constrained decoding or None, sub-goals shown done or None) of one step; None when they were
        needed and did not come within ``timeout_s``."""
        # The guard only needs to wait once a KG publisher exists: a planner fed rationales alone (no
        # kg_node on the graph) must not stall on every step for facts that never come.
        if not (constrained or (guarded and len(self))):
            return None, [], None, None
        facts = self.wait(episode, step, timeout_s)
        if facts is None:
            return None
        if not constrained:
            return None, facts[1], None, None
        return facts[0], facts[1], facts[2] or None, facts[3]

    def wait(self, episode: int, step: int, timeout_s: float) -> StepFacts | None:
        """The facts of (episode, step), waiting up to ``timeout_s`` for them; None if they never came."""
        with self._cond:
            self._cond.wait_for(lambda: (episode, step) in self._facts, timeout_s)
            return self._facts.get((episode, step))

    def clear(self) -> None:
        """Forget every step (a cleanup: a later run numbers its episodes afresh)."""
        with self._cond:
            self._facts.clear()
