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
from deder_kg_node.goal_reader import RULES, EpisodeReading, GoalReader, served_reader
from deder_kg_node.graph import KGConfig
from deder_kg_node.sequencer import Drop, StepSequencer


@dataclass(frozen=True)
class Rejection:
    """An observation U or V could not take (the node keeps running)."""

    reason: str


class StepServer:
    """The task, the graph and the step sequencer of the current episode."""

    def __init__(self, steps: StepSequencer, policy_dir: str = "", goal_reader: str = RULES) -> None:
        self.steps = steps
        self.policy_dir = policy_dir  # where serving.json's goal_reader folder is found
        self.task = ""
        self.graph: EpisodeKG | None = None
        self.reading: EpisodeReading | None = None  # the learned reader's reading of this episode's instruction
        self._readers: dict[str, GoalReader | None] = {RULES: None}
        self.reader_problem = ""  # why this episode's goal_reader could not be loaded ("" : it was)
        if (reader := self.reader(goal_reader)) is not None:
            reader.read("warm up")  # the encoder loads now, not at the first episode's start
        self._first_plan = True  # no plan of this episode has come yet (:meth:`first_plan`)

    def reader(self, spec: str) -> GoalReader | None:
        """The goal reader serving.json's ``goal_reader`` ``spec`` names, loaded once (ValueError: not a
        reader folder; ``StepServer(goal_reader=...)`` loads the served one at start-up)."""
        if spec not in self._readers:
            self._readers[spec] = served_reader(self.policy_dir, spec)
        return self._readers[spec]

    def begin(self, task: str, config: KGConfig, search_memory: bool = True, seen_goal: bool = True,
              goal_reader: str = RULES) -> list[Drop]:
        """A new episode: an empty graph for ``task``, step 0, no previous plan (``search_memory``: as
        EpisodeKG's). With a learned ``goal_reader`` (not ``rules``) a human instruction is read now, and
        the episode goes on under the goal read (:attr:`reading`), its doubtful slots settled on the room
        as the graph shows it (``EpisodeKG.goal_reading``), as ``DederPolicy.reset`` does."""
        try:
            reader, self.reader_problem = self.reader(goal_reader), ""
        except ValueError as err:  # a goal_reader set at run time to no reader: the word rules, reported
            reader, self.reader_problem = None, str(err)
        self.reading = reader.episode(task) if reader is not None else None
        self.task = self.reading.goal if self.reading is not None else task
        self.graph = EpisodeKG(config, search_memory, seen_goal)
        self.graph.reset(self.task)
        self.graph.goal_reading = self.reading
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
            entities = self.graph.entities()
            afford = sorted(self.graph.affordable_plans(entities))
            yield KnowledgeGraph(  # latency_ms: the whole step's work here, the payload's lists included
                episode=obs.episode, step=obs.step, triples=[tuple(t) for t in triples], task=self.task,
                total_triples=len(self.graph.kg), stamp=obs.stamp, entities=sorted(entities),
                avoid=sorted(self.graph.futile), afford=afford, latency_ms=(time.perf_counter() - started) * 1000.0,
            )
