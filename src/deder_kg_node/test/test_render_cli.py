"""PNG rendering of the KG and the ``deder kg show`` command on real transcripts and a text log."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from deder_kg_node.render import _roles, layout, render_triples, triples_to_graph
from deder_kg_node.replay import load_text_log, load_transcripts, replay

cli = pytest.importorskip("deder_training.cli")
TRANSCRIPT = Path(__file__).resolve().parents[3].parent / "shared" / "data" / "alfworld" / "transcripts" / "valid_seen.jsonl"
LOG = """You are in the middle of a room. Looking quickly around you, you see a desk 1, a drawer 2, and a drawer 1.

Your task is to: look at alarmclock under the desklamp.
> go to desk 1
You arrive at loc 14. On the desk 1, you see a alarmclock 2, and a desklamp 1.
> use desklamp 1
You turn on the desklamp 1.
"""
TRIPLES = [("Agent", "At", "Desk"), ("AlarmClock", "On", "Desk x2"), ("DeskLamp", "Is", "On"), ("Agent", "Did", "GotoLocation Desk")]


def _is_png(path: Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_render_writes_png_and_counts_move_to_edges(tmp_path: Path) -> None:
    graph = triples_to_graph(TRIPLES)
    assert graph.has_edge("AlarmClock", "Desk", key="On x2") and "Desk x2" not in graph
    roles = _roles([(s, r.split()[0], o) for s, o, r in graph.edges(keys=True)])
    assert roles["Agent"] == "agent" and roles["Desk"] == "receptacle" and roles["On"] == "state"
    pos = layout(graph, roles)
    assert pos == layout(graph, roles) and pos["GotoLocation Desk"][0] < pos["Agent"][0] < pos["Desk"][0]
    out = render_triples(TRIPLES, tmp_path / "a" / "kg.png", "test", highlight=TRIPLES[:2])
    assert _is_png(out)
    with pytest.raises(ValueError, match="empty"):
        render_triples([], tmp_path / "b.png")


def test_text_log_replay(tmp_path: Path) -> None:
    path = tmp_path / "run.txt"
    path.write_text(LOG)
    episode = load_text_log(path)
    assert len(episode.steps) == 3 and episode.steps[1][0] == "go to desk 1"
    *_, (i, kg, _, task) = list(replay(episode))
    assert i == 2 and task == "look at alarmclock under the desklamp" and ("DeskLamp 1", "Is", "On") in kg
    (tmp_path / "empty.txt").write_text("> go to desk 1\nYou arrive.")
    with pytest.raises(ValueError, match="no initial observation"):
        load_text_log(tmp_path / "empty.txt")
    (tmp_path / "bad.jsonl").write_text('{"game": 1}\n')
    with pytest.raises(ValueError, match="bad.jsonl:1"):
        load_transcripts(tmp_path / "bad.jsonl")


def test_cli_show_log_json_and_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "run.txt"
    path.write_text(LOG)
    code = cli.main(["kg", "show", "--log", str(path), "--all-steps", "--encoder", "lexical", "--json",
                     "--out", str(tmp_path / "png")])
    assert code == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["step"] for r in rows] == [0, 1, 2]
    assert rows[2]["subgraph"].startswith("Agent Task look at alarmclock under the desklamp")
    assert "DeskLamp Is On" in rows[2]["subgraph"] and all(_is_png(Path(p)) for p in rows[2]["png"])


@pytest.mark.skipif(not TRANSCRIPT.is_file(), reason="shared transcripts not present")
def test_cli_show_transcript_and_bad_input(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["kg", "show", "--transcript", str(TRANSCRIPT), "--game", "3", "--step", "1",
                     "--encoder", "lexical", "--no-png"]) == 0
    out = capsys.readouterr().out
    assert "[step 1]" in out and "retrieved" in out
    assert cli.main(["kg", "show", "--transcript", str(TRANSCRIPT), "--game", "100000", "--no-png"]) == 2
    assert cli.main(["kg", "show", "--transcript", str(TRANSCRIPT), "--step", "99", "--no-png"]) == 2
    assert cli.main(["kg", "show", "--transcript", str(tmp_path / "missing.jsonl"), "--no-png"]) == 2
    assert "error:" in capsys.readouterr().out
