"""The "− KG" ablation's input: Φ_R reads the raw observation history (newest first, the last k steps)
instead of V's subgraph, while the KG is still kept for the entities and the no-progress guard."""

from __future__ import annotations

import json

import pytest
from deder_kg_node.episode import EpisodeKG
from deder_kg_node.graph import KGConfig
from deder_kg_node.node_config import load_kg_config

OBS = ["You arrive at countertop 1. On the countertop 1, you see a apple 1.",
       "You pick up the apple 1 from the countertop 1.",
       "You arrive at fridge 1. The fridge 1 is closed."]
PLANS = [None, "PickupObject Apple CounterTop", "GotoLocation Fridge"]


def test_history_is_the_last_steps_newest_first_and_the_kg_is_still_kept() -> None:
    kg = EpisodeKG(KGConfig(encoder="lexical", reasoner_input="history", history_steps=2))
    kg.reset("put a cold apple in countertop.")
    texts = [kg.observe_text(o, a) for o, a in zip(OBS, PLANS, strict=True)]
    assert texts[0] == OBS[0]
    assert texts[2] == f"GotoLocation Fridge -> {OBS[2]} || PickupObject Apple CounterTop -> {OBS[1]}"
    assert {"Apple", "Fridge"} <= kg.entities()  # constrained decoding still sees the KG's objects
    subgraph = EpisodeKG(KGConfig(encoder="lexical"))
    subgraph.reset("put a cold apple in countertop.")
    assert "Holding" in [subgraph.observe_text(o, a) for o, a in zip(OBS, PLANS, strict=True)][1]
    kg.reset("another task")
    assert kg.observe_text(OBS[0], None) == OBS[0]  # a new episode forgets the last one's history


def test_kg_node_refuses_the_in_process_ablation(tmp_path) -> None:
    (tmp_path / "kg_config.json").write_text(json.dumps(KGConfig(reasoner_input="history").to_dict()))
    with pytest.raises(ValueError, match="in-process ablation"):
        load_kg_config(str(tmp_path))
    with pytest.raises(ValueError, match="reasoner_input"):
        KGConfig(reasoner_input="raw")
