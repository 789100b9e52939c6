"""V: δ filters in the expected direction, top-k bounds the size, output is deterministic and canonical."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from deder_kg_node.embeddings import LexicalEncoder, SentenceEncoder
from deder_kg_node.graph import AGENT, DEFAULT_PINNED, EmbodiedKG, KGConfig
from deder_kg_node.retrieval import (
    candidates,
    natural_text,
    retrieve_subgraph,
    retrieve_with_config,
    score_candidates,
)
from deder_kg_node.update import update_graph

TASK = "put a clean ladle in countertop"
STEPS = [
    (None, "You are in the middle of a room. Looking quickly around you, you see a cabinet 3, a cabinet 2, a cabinet 1, "
           "a countertop 2, a countertop 1, a drawer 1, a fridge 1, a sinkbasin 1, and a toaster 1.\n\nYour task is to: "
           f"{TASK}."),
    ("go to countertop 1", "You arrive at loc 5. On the countertop 1, you see a ladle 1, a potato 2, a potato 1, and a pen 1."),
    ("take ladle 1 from countertop 1", "You pick up the ladle 1 from the countertop 1."),
    ("go to cabinet 1", "You arrive at loc 7. The cabinet 1 is closed."),
    ("go to cabinet 2", "You arrive at loc 8. The cabinet 2 is closed."),
    ("go to sinkbasin 1", "You arrive at loc 9. On the sinkbasin 1, you see nothing."),
]
OBS = "You clean the ladle 1 using the sinkbasin 1."


@pytest.fixture(scope="module")
def minilm() -> SentenceEncoder:
    torch.set_num_threads(1)
    return SentenceEncoder()


def _kg() -> EmbodiedKG:
    kg = EmbodiedKG()
    for action, obs in STEPS:
        update_graph(kg, action, obs)
    return update_graph(kg, "clean ladle 1 with sinkbasin 1", OBS)


@pytest.mark.parametrize("encoder", ["minilm", "lexical"])
def test_higher_delta_retrieves_a_subset(encoder: str, minilm: SentenceEncoder) -> None:
    scorer = minilm if encoder == "minilm" else LexicalEncoder()
    kg = _kg()
    sizes, previous = [], None
    for delta in (-1.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0):
        got = retrieve_subgraph(kg, OBS, TASK, delta, scorer, top_k=1000, pinned=())
        sizes.append(len(got))
        if previous is not None:
            assert set(got) <= set(previous), delta
        previous = got
    assert sizes[0] == len(candidates(kg)) and sizes[-1] <= 1
    assert sizes[0] > sizes[3] > sizes[-2]  # δ really changes what is retrieved
    # The freshly cleaned ladle is among the most relevant facts for both relevance functions.
    assert ("Ladle", "Is", "Clean") in retrieve_subgraph(kg, OBS, TASK, 0.5, scorer, top_k=1000, pinned=())


def test_top_k_bounds_size_and_pinned_survive(minilm: SentenceEncoder) -> None:
    kg = _kg()
    got = retrieve_subgraph(kg, OBS, TASK, -1.0, minilm, top_k=4)
    assert len(got) == 4
    assert got[0] == (AGENT, "Task", TASK) and (AGENT, "Holding", "Ladle") in got and (AGENT, "At", "SinkBasin") in got
    high = retrieve_subgraph(kg, OBS, TASK, 1.0, minilm)
    assert {r for _, r, _ in high} == {"Task", "At", "Holding", "Did"}  # the whole plan history is kept
    assert [o for _, r, o in high if r == "Did"] == [
        "GotoLocation CounterTop", "PickupObject Ladle CounterTop", "GotoLocation Cabinet x2",
        "GotoLocation SinkBasin", "CleanObject Ladle SinkBasin",
    ]
    # Pinning "Has" keeps the room's receptacle listing whatever its score.
    with_room = retrieve_subgraph(kg, OBS, TASK, 1.0, minilm, pinned=(*DEFAULT_PINNED, "Has"))
    assert {r for _, r, _ in with_room} == {"Task", "At", "Holding", "Did", "Has"}
    assert ("Room", "Has", "Cabinet x3") in with_room
    only_state = retrieve_subgraph(kg, OBS, TASK, 1.0, minilm, pinned=("Task", "At", "Holding"))
    assert {r for _, r, _ in only_state} == {"Task", "At", "Holding"}


def test_type_level_merges_with_counts_and_instance_level_keeps_numbers() -> None:
    kg = _kg()
    typed = retrieve_subgraph(kg, OBS, TASK, -1.0, "lexical", top_k=1000)
    assert ("Potato", "On", "CounterTop x2") in typed and ("Room", "Has", "Cabinet x3") in typed
    assert (AGENT, "Did", "GotoLocation Cabinet x2") in typed
    inst = retrieve_subgraph(kg, OBS, TASK, -1.0, "lexical", top_k=1000, level="instance")
    assert ("Potato 2", "On", "CounterTop 1") in inst and ("Cabinet 2", "Is", "Closed") in inst
    with pytest.raises(ValueError, match="level"):
        retrieve_subgraph(kg, OBS, TASK, 0.1, "lexical", level="room")


def test_output_is_deterministic_and_canonically_ordered(minilm: SentenceEncoder) -> None:
    kg = _kg()
    first = retrieve_subgraph(kg, OBS, TASK, 0.3, minilm)
    # A fresh encoder with an empty, differently filled cache must give the very same list.
    other = SentenceEncoder()
    other.encode(["something unrelated", "Fridge Is Open", OBS + " (noise)"])
    assert retrieve_subgraph(kg, OBS, TASK, 0.3, other) == first
    relations = [r for _, r, _ in first]
    assert relations[0] == "Task" and relations[-1] in ("Did", "Failed")
    blocks = [0 if r == "Task" else 1 if r in ("At", "Holding") else 3 if r in ("Did", "Failed") else 2 for r in relations]
    assert blocks == sorted(blocks)


def test_config_defaults_and_natural_text() -> None:
    kg = _kg()
    got = retrieve_with_config(kg, OBS, TASK, KGConfig(encoder="lexical", top_k=8))
    assert 3 <= len(got) <= 8
    assert natural_text(("AlarmClock", "On", "SinkBasin")) == "alarm clock on sink basin"
    assert retrieve_subgraph(EmbodiedKG(), OBS, TASK, 0.3, "lexical") == []


def test_two_processes_worth_of_history_retrieve_the_same(minilm: SentenceEncoder) -> None:
    """KgNode and the in-process policy have different cache histories; their subgraphs must agree exactly."""
    from pathlib import Path

    from deder_kg_node.replay import load_transcripts, replay

    path = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "alfworld" / "transcripts" / "valid_seen.jsonl"
    if not path.is_file():
        pytest.skip("shared transcripts not present")
    episodes = load_transcripts(path)[::20][:7]
    warm = minilm  # has encoded other texts in other batches before
    fresh = SentenceEncoder()
    for episode in reversed(episodes):  # a different order fills the caches differently
        for _, kg, obs, task in replay(episode):
            retrieve_subgraph(kg, obs, task, None, warm)
    for episode in episodes:
        for _, kg, obs, task in replay(episode):
            assert retrieve_subgraph(kg, obs, task, None, fresh) == retrieve_subgraph(kg, obs, task, None, warm)
            cands = candidates(kg)
            # Not just the same list: the very same scores, bit for bit.
            np.testing.assert_array_equal(
                score_candidates(cands, obs, task, fresh), score_candidates(cands, obs, task, warm)
            )
