"""kg_node's serving of one episode's steps, as plain logic (no rclpy): the sequencer's ready observations
go through EpisodeKG (U, then V) into KnowledgeGraph payloads. What is not served comes out as a
``sequencer.Drop`` (a stale observation) or a :class:`Rejection` (U/V failed on it); the node counts both
on ``/diagnostics`` and publishes the payloads."""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass

from deder_msgs_py.schemas import KnowledgeGraph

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

    def begin(self, task: str, config: KGConfig, search_memory: bool = True) -> list[Drop]:
        """A new episode: an empty graph for ``task``, step 0, no previous plan (``search_memory``: as
        EpisodeKG's)."""
        self.task = task
        self.graph = EpisodeKG(config, search_memory)
        self.graph.reset(task)
        return self.steps.begin()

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
            if self.steps.newer_waiting():  # folded into the graph; only the newest is published
                yield Drop("stale", f"episode {obs.episode} step {obs.step}")
                continue
            yield KnowledgeGraph(
                episode=obs.episode, step=obs.step, triples=[tuple(t) for t in triples], task=self.task,
                total_triples=len(self.graph.kg), stamp=obs.stamp,
                latency_ms=(time.perf_counter() - started) * 1000.0,
                entities=sorted(self.graph.entities()), avoid=sorted(self.graph.futile),
                afford=sorted(self.graph.affordable_plans()),
            )
