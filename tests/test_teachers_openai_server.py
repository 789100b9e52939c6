"""The openai teacher against a real OpenAI-compatible server: ``transformers serve`` on 127.0.0.1 serving
the SmolLM2 GGUF, started and stopped by a fixture, checked at /health before use."""

from __future__ import annotations

import json

import pytest
import requests
from test_rationales_data import fixture_rows, write_rows

from deder_training.rationales import build_rationale_dataset
from deder_training.teachers import TeacherRequest, make_teacher

pytestmark = pytest.mark.slow


def test_served_model_answers_through_the_openai_teacher(served_smollm2):
    base_url, model = served_smollm2
    listed = requests.get(f"{base_url}/models", timeout=10).json()
    assert model in [m["id"] for m in listed["data"]]
    teacher = make_teacher({"kind": "openai", "base_url": base_url, "model": model, "timeout_s": 120})
    reply = teacher.complete(TeacherRequest(
        messages=({"role": "user", "content": "Say yes or no: is an apple a fruit?"},), max_new_tokens=4))
    assert reply.text.strip() and reply.completion_tokens > 0 and reply.prompt_tokens > 5


def test_build_through_transformers_serve_end_to_end(tmp_path, served_smollm2):
    base_url, model = served_smollm2
    rows = fixture_rows()[1:3]
    expert = write_rows(tmp_path / "dexp.jsonl", rows)
    teacher = {"kind": "openai", "base_url": base_url, "model": model, "timeout_s": 120, "concurrency": 2,
               "max_new_tokens": 8, "critic_max_new_tokens": 3}
    # No critic retries here (the in-process SmolLM2 test covers them): 2 x (7 + 3) requests.
    config = {"k": 1, "max_retries": 0, "critic": "llm", "critic_votes": 3, "wave": 2}
    out = build_rationale_dataset(expert, tmp_path / "rtn", teacher, config, progress=False)
    accepted = [json.loads(x) for x in out.read_text().splitlines()]
    rejected = [json.loads(x) for x in (tmp_path / "rtn" / "rejected.jsonl").read_text().splitlines()]
    assert sorted(r["step"] for r in accepted + rejected) == [1, 2]
    manifest = json.loads((tmp_path / "rtn" / "manifest.json").read_text())
    summary = manifest["summary"]
    assert manifest["teacher"]["label"] == f"openai:{model}"
    assert summary["errors"] == 0 and summary["completion_tokens"] > 0
    attempts = sum(1 + r["retries"] for r in accepted + rejected)
    assert summary["calls"] + summary["cache_hits"] == attempts * (7 + 3)
    for row in accepted + rejected:
        assert len(row["rationales"]) == 7
    first = out.read_bytes()
    build_rationale_dataset(expert, tmp_path / "rtn", teacher, config, progress=False)
    again = json.loads((tmp_path / "rtn" / "manifest.json").read_text())["summary"]
    assert again["calls"] == 0 and out.read_bytes() == first
