"""KgFacts: the KG facts of recent steps, waited for by the inference (plain logic)."""

import threading
import time

from deder_planner_node.kg_facts import KgFacts


def test_facts_are_kept_per_step_up_to_capacity() -> None:
    facts = KgFacts(capacity=2)
    assert len(facts) == 0 and facts.wait(0, 0, 0.0) is None
    facts.add(0, 0, {"Pen"}, [])
    facts.add(0, 1, {"Pen", "Desk"}, ["GotoLocation Desk"], ["PickupObject Pen Desk", "End"])
    facts.add(0, 2, {"Mug"}, [])
    assert len(facts) == 2 and facts.wait(0, 0, 0.0) is None  # the oldest step went
    assert facts.wait(0, 1, 0.0) == ({"Pen", "Desk"}, ["GotoLocation Desk"], ["PickupObject Pen Desk", "End"], None)
    assert facts.for_step(0, 1, True, True, 0.0)[2] == ["PickupObject Pen Desk", "End"]
    assert facts.for_step(0, 1, False, True, 0.0)[2] is None  # unconstrained: no restriction
    assert facts.for_step(0, 2, True, True, 0.0)[2] is None  # a publisher that sent no afforded plans
    facts.clear()
    assert len(facts) == 0


def test_a_waiting_step_wakes_when_its_facts_arrive() -> None:
    facts = KgFacts()
    adder = threading.Thread(target=facts.add, args=(1, 3, {"Apple"}, []))  # the KG callback, another group
    started = time.monotonic()
    adder.start()
    try:
        assert facts.wait(1, 3, 5.0) == ({"Apple"}, [], [], None)
    finally:
        adder.join()
    assert time.monotonic() - started < 4.0  # woken, not timed out


def test_a_kg_message_brings_the_sub_goals_its_triples_show_done() -> None:
    from deder_msgs_py.schemas import KnowledgeGraph

    facts = KgFacts()
    triples = [("Agent", "At", "Desk"), ("Pen", "On", "Desk"), ("DeskLamp", "Is", "On")]
    facts.add_kg(KnowledgeGraph(episode=0, step=4, task="put some pen on desk", triples=triples, afford=["End"]))
    facts.add_kg(KnowledgeGraph(episode=0, step=5, task="put some pen on desk", triples=triples))
    assert facts.for_step(0, 4, True, True, 0.0)[3] == {"put pen in desk", "turn on desklamp", "near pen", "at desk"}
    assert facts.for_step(0, 4, False, True, 0.0)[3] is None  # unconstrained: End unchecked
    assert facts.for_step(0, 5, True, True, 0.0)[3] is None  # a KG that affords nothing: End unchecked
