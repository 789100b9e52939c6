"""Topic table matches docs/ros.md; prompt formats are deterministic and shared."""

from __future__ import annotations

import pytest

from deder_msgs_py import prompts, topics


@pytest.mark.parametrize(
    ("name", "msg_type", "depth", "latched", "payload"),
    [
        ("/deder/task", "std_msgs/msg/String", 1, True, "text"),
        ("/deder/observation", "std_msgs/msg/String", 1000, False, "text"),
        ("/deder/kg", "deder_interfaces/msg/KnowledgeGraph", 1, False, "kg"),
        ("/deder/rationales", "deder_interfaces/msg/RationaleSet", 1, False, "rationales"),
        ("/deder/plan", "std_msgs/msg/String", 1, True, "text"),
        ("/deder/plan_info", "deder_interfaces/msg/PlanInfo", 10, False, "plan"),
    ],
)
def test_topic_table_matches_design(name: str, msg_type: str, depth: int, latched: bool, payload: str) -> None:
    spec = topics.topic_spec(name)
    assert spec.msg_type == msg_type and spec.payload == payload
    assert (spec.qos.depth, spec.qos.reliable, spec.qos.transient_local) == (depth, True, latched)


def test_namespaced_lookup_and_unknown_topic() -> None:
    assert topics.qos_for("/robot1/deder/plan").transient_local
    with pytest.raises(KeyError, match="unknown topic"):
        topics.topic_spec("/chatter")
    with pytest.raises(ValueError, match="depth"):
        topics.QosSpec(depth=0)


def test_prompt_formats() -> None:
    g = prompts.format_subgraph([("Apple", "On", "CounterTop"), ("Agent", "Holding", "Knife")])
    assert g == "Apple On CounterTop; Agent Holding Knife"
    assert prompts.reasoner_input("  put apple in fridge ", g) == f"task: put apple in fridge graph: {g}"
    assert prompts.planner_input([" a ", "b"]).endswith("a | b => ")
    assert len(prompts.QUERIES) == len(prompts.QUERY_NAMES) == prompts.M_RATIONALES == 7
    it = prompts.iterative_reasoner_input("t", g, prompts.QUERIES[1], ["goal is x"])
    assert prompts.QUERIES[1] in it and "previous: goal is x" in it


def test_the_topic_table_in_docs_ros_md_is_the_code_table() -> None:
    import re
    from pathlib import Path

    from deder_msgs_py.topics import TOPICS

    doc = Path(__file__).resolve().parents[3] / "docs" / "ros.md"
    rows = re.findall(r"^\| `(/[\w/]+)` \| `([\w/]+)` \| [^|]+ \| (\d+), (reliable|best effort), "
                      r"(transient-local|volatile) \|$", doc.read_text(), re.M)
    documented = {name: (msg, int(depth), rel == "reliable", dur == "transient-local")
                  for name, msg, depth, rel, dur in rows}
    actual = {name: (spec.msg_type.replace("/msg/", "/"), spec.qos.depth, spec.qos.reliable, spec.qos.transient_local)
              for name, spec in TOPICS.items()}
    assert documented == actual
