"""kg_node's serving of one episode's steps, as plain logic (no rclpy): the sequencer's ready observations
go through EpisodeKG (U, then V) into KnowledgeGraph payloads. What is not served comes out as a
``sequencer.Drop`` (a stale observation) or a :class:`Rejection` (U/V failed on it); the node counts both
on ``/diagnostics`` and publishes the payloads."""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from deder_msgs_py.schemas import KnowledgeGraph
from deder_task.goal_grounding import instruction_goal

from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import KGConfig
from deder_kg_node.sequencer import Drop, StepSequencer


@dataclass(frozen=True)
class Rejection:
    """An observation U or V could not take (the node keeps running)."""

    reason: str


class StepServer:
    """The task, the graph and the step sequencer of the current episode."""

    def __init__(self, steps: StepSequencer) -> None:
        self.steps = steps
        self.task = ""
        self.graph: EpisodeKG | None = None
        self._first_plan = True  # no plan of this episode has come yet (:meth:`first_plan`)

    def begin(self, task: str, config: KGConfig, search_memory: bool = True, seen_goal: bool = True) -> list[Drop]:
        """A new episode: an empty graph for ``task``, step 0, no previous plan (``search_memory``: as
        EpisodeKG's)."""
        self.task = task
        self.graph = EpisodeKG(config, search_memory, seen_goal)
        self.graph.reset(task)
        self._first_plan = True
        return self.steps.begin()

    def first_plan(self, rationales: Sequence[str], translate_goal: bool) -> str | None:
        """Note a plan of the current episode; for its first, with ``translate_goal``, read a human
        instruction as the goal template that plan's goal rationale grounds to
        (``deder_task.goal_grounding.instruction_goal``) and go on under it: from the next step the
        payloads carry it as the task, and the graph is kept (``EpisodeKG.retask``). What
        ``DederPolicy(translate_goal=True)`` does after its first step. Returns the goal taken, or None
        (a later plan, the switch off, a templated task, a goal rationale that grounds to none)."""
        if not self._first_plan or self.graph is None:
            return None
        self._first_plan = False
        goal = instruction_goal(self.task, rationales) if translate_goal else None
        if goal is None or goal == self.task:
            return None
        self.task = goal
        self.graph.retask(goal)
        return goal

    def serve(self, config: KGConfig) -> Iterator[KnowledgeGraph | Drop | Rejection]:
        """Every observation ready to serve, in order, with ``config`` in force (δ / top_k set at run
        time apply from this step on). Call ``steps.published(step)`` for a payload sent before taking
        the next item: the next observation then waits for that step's plan."""
        while (ready := self.steps.next_ready()) is not None:
            obs, last_action = ready
            started = time.perf_counter()
            self.graph.config = config  # EpisodeKG: the one U-then-V shared with the in-process policy
            try:
                triples = self.graph.observe(obs.text, last_action)
            except Exception as err:  # noqa: BLE001 - no single observation may take the node down
                yield Rejection(f"U/V failed: {type(err).__name__}: {err}")
                continue
            self.task = self.graph.task  # U may have grounded the goal's lamp or receptacle on the room (EpisodeKG.observe)
            if self.steps.newer_waiting():  # folded into the graph; only the newest is published
                yield Drop("folded", f"episode {obs.episode} step {obs.step}")
                continue
            yield KnowledgeGraph(
                episode=obs.episode, step=obs.step, triples=[tuple(t) for t in triples], task=self.task,
                total_triples=len(self.graph.kg), stamp=obs.stamp,
                latency_ms=(time.perf_counter() - started) * 1000.0,
                entities=sorted(self.graph.entities()), avoid=sorted(self.graph.futile),
                afford=sorted(self.graph.affordable_plans()),
            )
