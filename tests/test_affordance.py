"""The KG's affordance built from the facts (``affordable_plans``) against its definition, every grammatical
plan tried one by one (``affordable(admissible_plans(...))``): the same plans in the same order."""

from __future__ import annotations

import random

from deder_kg_node.affordance import affordable, affordable_plans
from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import KGConfig
from deder_msgs_py.plans import admissible_plans


def _reference(entities: set[str], triples: list[tuple[str, str, str]]) -> list[str]:
    return affordable(admissible_plans(entities), triples)


def test_built_from_the_facts_equals_trying_every_plan_on_expert_episodes() -> None:
    """Every step of 60 expert episodes (every task type) and of the same episodes with a random plan
    now and then (failed plans, odd places, things held where the expert holds none)."""
    from deder_training.data.expert_dataset import run_expert_episode, solvable_tasks

    tasks, _ = solvable_tasks(60, seed=5)
    rng = random.Random(0)
    steps = nonempty = 0
    for task in tasks:
        kg = EpisodeKG(KGConfig(encoder="lexical"))
        kg.reset(task.description)
        for row in run_expert_episode(task).rows:
            kg.observe(row["observation"], row["prev_plan"] or None)
            entities, triples = kg.entities(), kg.kg.triples()
            got = affordable_plans(entities, triples)
            assert got == _reference(entities, triples), (task.task_id, row["step"])
            assert got == kg.affordable_plans()
            steps += 1
            nonempty += len(got) > 1
            # the same facts with one triple dropped, or the agent moved or holding something
            extra = list(triples)
            if extra and rng.random() < 0.5:
                extra.pop(rng.randrange(len(extra)))
            names = sorted({s for s, _, _ in triples} | {o for _, _, o in triples})
            extra.append(("Agent", rng.choice(["At", "Holding"]), rng.choice(names)))
            extra.append((rng.choice(names), "Is", rng.choice(["Closed", "Open", "Sliced"])))
            assert affordable_plans(entities, extra) == _reference(entities, extra), (task.task_id, row["step"])
    assert steps > 300 and nonempty > steps // 2


def test_names_the_grammar_refuses_are_left_out_as_before() -> None:
    """Names of two words, names not among the entities, an object that is its own receptacle and the
    appliances' fixed words: what ``admissible_plans`` never writes, the built list never holds."""
    triples = [("Agent", "At", "Microwave 1"), ("Agent", "Holding", "Apple 1"), ("Apple 1", "On", "Microwave 1"),
               ("Bread 1", "In", "Microwave 1"), ("Microwave 1", "Is", "Closed"), ("Room", "Has", "Fridge 1"),
               ("Knife 1", "On", "CounterTop 1"), ("Microwave", "On", "Microwave 1")]
    for entities in ({"Apple", "Microwave", "Bread", "Fridge"}, {"Apple", "Fridge"}, {"Two words", "Apple", "Bread"},
                     set(), {"Microwave"}):
        assert affordable_plans(entities, triples) == _reference(entities, triples), entities
    assert "HeatObject Apple Microwave" in affordable_plans({"Apple"}, triples)  # the appliance is the plan's word
