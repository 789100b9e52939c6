"""kg_node's serving of ready steps without ROS: U then V per observation, stale ones folded in but not
published, a failing observation rejected while the episode goes on."""

from __future__ import annotations

from deder_kg_node.graph import KGConfig
from deder_kg_node.sequencer import Drop, StepSequencer
from deder_kg_node.step_server import Rejection, StepServer
from deder_msgs_py.schemas import KnowledgeGraph

CONFIG = KGConfig(encoder="lexical")
TASK = "put a clean apple in fridge."
OBS = ["You arrive at countertop 1. On the countertop 1, you see a apple 1, and a knife 1.",
       "You pick up the apple 1 from the countertop 1.",
       "You arrive at sinkbasin 1. On the sinkbasin 1, you see nothing.",
       "You clean the apple 1 using the sinkbasin 1."]


def started() -> StepServer:
    server = StepServer(StepSequencer({"max_pending": 8, "plan_timeout_s": 5.0}))
    assert server.begin(TASK, CONFIG) == []
    return server


def test_each_ready_observation_becomes_one_subgraph_of_its_step() -> None:
    server = started()
    server.steps.add_observation(OBS[0], 10.0)
    (first,) = list(server.serve(CONFIG))
    assert isinstance(first, KnowledgeGraph) and (first.episode, first.step, first.task) == (0, 0, TASK)
    assert first.stamp == 10.0 and first.total_triples >= len(first.triples) > 0
    assert any("apple" in " ".join(t).lower() for t in first.triples)
    server.steps.published(first.step)
    server.steps.add_observation(OBS[1], 11.0)
    assert list(server.serve(CONFIG)) == []  # o_1 waits for a_0
    server.steps.add_plan(0, 0, "PickupObject Apple CounterTop")
    (second,) = list(server.serve(CONFIG))
    assert second.step == 1 and any(t[1] == "Holding" for t in second.triples)
    # The plans the KG affords travel with the subgraph: holding the apple, it can only go on with it.
    assert "End" in first.afford and "PickupObject Apple CounterTop" in first.afford
    assert "PickupObject Apple CounterTop" not in second.afford and "GotoLocation SinkBasin" not in second.afford
    assert "PutObject Apple CounterTop" in second.afford  # put back: afforded (the guard is what avoids it)


def test_an_older_queued_observation_is_folded_in_and_counted_as_folded() -> None:
    server = started()
    server.steps.add_observation(OBS[0], 1.0)
    server.steps.add_observation(OBS[1], 2.0)
    out = list(server.serve(CONFIG))
    assert out[0] == Drop("folded", "episode 0 step 0")
    assert isinstance(out[1], KnowledgeGraph) and out[1].step == 1
    assert any(t[1] == "Holding" for t in out[1].triples)  # the stale step's effects stay in g


def test_a_failing_observation_is_a_rejection_and_the_next_one_is_served() -> None:
    server = started()
    real = server.graph.observe
    server.graph.observe = lambda text, last: (_ for _ in ()).throw(ValueError("bad text"))
    server.steps.add_observation(OBS[0], 1.0)
    assert list(server.serve(CONFIG)) == [Rejection("U/V failed: ValueError: bad text")]
    server.graph.observe = real
    server.steps.add_observation(OBS[2], 2.0)
    (out,) = list(server.serve(CONFIG))
    assert isinstance(out, KnowledgeGraph) and out.step == 1


def test_a_new_episode_starts_an_empty_graph() -> None:
    server = started()
    server.steps.add_observation(OBS[0], 1.0)
    (first,) = list(server.serve(CONFIG))
    server.steps.published(first.step)
    server.begin("heat some egg and put it in garbagecan.", CONFIG)
    server.steps.add_observation(OBS[2], 2.0)
    (out,) = list(server.serve(CONFIG))
    assert (out.episode, out.step, out.task) == (1, 0, "heat some egg and put it in garbagecan.")
    assert not any("apple" in " ".join(t).lower() for t in out.triples)


def test_the_search_memory_parameter_reaches_the_episode_graph() -> None:
    """kg_node's ``search_memory`` parameter: each episode's graph is built with it (on by default)."""
    server = StepServer(StepSequencer({"max_pending": 8, "plan_timeout_s": 5.0}))
    server.begin(TASK, CONFIG)
    assert server.graph.search_memory
    server.begin(TASK, CONFIG, search_memory=False)
    assert not server.graph.search_memory
