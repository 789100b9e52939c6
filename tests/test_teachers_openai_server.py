"""The openai teacher against a real OpenAI-compatible server: ``transformers serve`` on 127.0.0.1 serving
the SmolLM2 GGUF, started and stopped by a fixture, checked at /health before use."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import requests
from test_rationales_data import fixture_rows, write_rows

from deder_training.rationales import build_rationale_dataset
from deder_training.teachers import TeacherRequest, make_teacher
from deder_training.teachers.local_teacher import smollm2_gguf_path

pytestmark = pytest.mark.slow
HEALTH_TIMEOUT_S = 240.0


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def served_smollm2(tmp_path_factory):
    """``transformers serve --host 127.0.0.1 --port P "<dir>:<file>.gguf"``; yields (base_url, model)."""
    gguf = smollm2_gguf_path()
    model = f"{gguf.parent}:{gguf.name}"
    port = _free_port()
    cli = Path(sys.executable).with_name("transformers")
    log = tmp_path_factory.mktemp("serve") / "serve.log"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "TRANSFORMERS_VERBOSITY": "error"}
    with open(log, "w") as sink:
        proc = subprocess.Popen([str(cli), "serve", "--host", "127.0.0.1", "--port", str(port), model],
                                stdout=sink, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + HEALTH_TIMEOUT_S
        while True:
            if proc.poll() is not None:
                pytest.fail(f"transformers serve exited with {proc.returncode}:\n{log.read_text()[-2000:]}")
            try:
                if requests.get(f"http://127.0.0.1:{port}/health", timeout=2).status_code == 200:
                    break
            except requests.RequestException:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"/health not ready after {HEALTH_TIMEOUT_S} s:\n{log.read_text()[-2000:]}")
            time.sleep(0.5)  # polling interval while waiting on a condition, not a fixed wait
        yield f"http://127.0.0.1:{port}/v1", model
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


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
