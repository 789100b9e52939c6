"""U on the project's simulator: every sentence parses, and every fact the KG holds is true in the world."""

from __future__ import annotations

import random

import pytest
from deder_kg_node.graph import AGENT, EmbodiedKG
from deder_kg_node.names import node_name
from deder_kg_node.parsing import parse_observation
from deder_kg_node.update import update_graph

sim_env = pytest.importorskip("deder_training.sim.env")
procgen = pytest.importorskip("deder_training.sim.procgen")

STATE_FLAGS = {"Open": "opened", "Hot": "hot", "Cool": "cool", "Clean": "clean", "Sliced": "sliced"}


def _check_against_world(kg: EmbodiedKG, world, where: str) -> None:
    """The agent alone changes this world, so nothing the KG remembers may be false."""
    node_of = {e.id: node_name(e.name) for e in world.entities.values()}
    id_of = {n: i for i, n in node_of.items()}
    held = kg.objects(AGENT, "Holding")
    assert held == ([node_of[world.holding]] if world.holding else []), where
    for (s, r, o) in kg.triples():
        if r in ("In", "On"):
            sid, oid = id_of[s], id_of[o]
            inside = world.contents.get(oid, []) + world.inner.get(oid, [])
            assert sid in inside, f"{where}: KG says {s} {r} {o}"
        elif r == "Is" and o in STATE_FLAGS:
            assert getattr(world.entities[id_of[s]], STATE_FLAGS[o]), f"{where}: KG says {s} Is {o}"
        elif r == "Is" and o == "Closed":
            assert not world.entities[id_of[s]].opened, where


def test_random_walks_parse_fully_and_stay_true() -> None:
    rng = random.Random(7)
    tasks = procgen.generate_tasks(21, seed=11, sliced_fraction=0.3)
    steps = 0
    for task in tasks:
        env = sim_env.AlfredEnv(task, max_steps=40)
        kg = EmbodiedKG()
        update_graph(kg, None, env.reset())
        assert kg.objects(AGENT, "Task") and kg.stats["unparsed"] == 0
        for i in range(40):
            options = env.admissible_commands() + ["look", "inventory", "PickupObject Apple CounterTop", "fly away"]
            command = rng.choice(options)
            result = env.step(command)
            update_graph(kg, command, result.observation)
            where = f"{task.task_id} step {i}: {command!r} -> {result.observation!r}"
            assert all(e.kind != "unparsed" for e in parse_observation(result.observation)), where
            _check_against_world(kg, env.state, where)
            steps += 1
            if result.done:
                break
    assert steps > 500 and kg.stats["unparsed"] == 0
