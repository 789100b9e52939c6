"""benchmarks/bench_kg.py runs end to end on a tiny budget and reports sane numbers."""

from __future__ import annotations

import importlib.util
import json
import random
from pathlib import Path

import pytest
from deder_kg_node.graph import EmbodiedKG

ROOT = Path(__file__).resolve().parents[3]
TRANSCRIPT = ROOT.parent / "shared" / "data" / "alfworld" / "transcripts" / "valid_seen.jsonl"


def _bench():
    spec = importlib.util.spec_from_file_location("bench_kg", ROOT / "benchmarks" / "bench_kg.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_prefill_reaches_the_cap() -> None:
    kg = EmbodiedKG(max_triples=1000)
    _bench().prefill(kg, 1000, random.Random(0))
    assert len(kg) == 1000


@pytest.mark.skipif(not TRANSCRIPT.is_file(), reason="shared transcripts not present")
def test_bench_runs_small(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench.json"
    code = _bench().main(["--encoders", "lexical", "--episodes", "2", "--sizes", "50", "--json", str(out)])
    assert code == 0 and "fewer tokens" in capsys.readouterr().out
    result = json.loads(out.read_text())
    timing, tokens = result["timing"][0], result["tokens"][0]
    assert timing["steps"] > 0 and 0 < timing["update_ms_median"] <= timing["update_ms_p99"]
    assert tokens["kg_prompt_tokens_mean"] < tokens["history_tokens_mean"] and 0 < tokens["saved_fraction"] < 1
