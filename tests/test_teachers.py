"""Teacher plumbing: the disk cache, config hygiene (the key is never written), and the OpenAI client's
handling of the faults a real server will not produce on demand (timeouts, 5xx, malformed bodies)."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
from test_rationales_data import fixture_rows, write_rows

from deder_training.rationales import build_rationale_dataset
from deder_training.rationales.critic import LLMCritic
from deder_training.teachers import (
    CachedTeacher,
    CallCache,
    Teacher,
    TeacherConfig,
    TeacherError,
    TeacherReply,
    TeacherRequest,
    make_teacher,
)
from deder_training.teachers.oracle_teacher import oracle_rationales

REQUEST = TeacherRequest(messages=({"role": "user", "content": "hi"},), max_new_tokens=4, purpose="query:goal")


class FaultyServer:
    """A chat-completions double; ``script(n, body, tries)`` picks the reply to the n-th request (``tries``:
    earlier requests with this same body): ("ok", text), ("500", ""), ("malformed", "") or ("timeout", "")."""

    def __init__(self, script: Callable[[int, dict, int], tuple[str, str]]) -> None:
        self.script, self.requests, self.lock, self.seen = script, [], threading.Lock(), {}
        self.in_flight = self.max_in_flight = 0
        double = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # keep pytest output clean
                pass

            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                key = json.dumps(body, sort_keys=True)
                with double.lock:
                    n = len(double.requests)
                    tries = double.seen.get(key, 0)
                    double.seen[key] = tries + 1
                    double.requests.append((body, self.headers.get("Authorization")))
                    double.in_flight += 1
                    double.max_in_flight = max(double.max_in_flight, double.in_flight)
                try:
                    self._reply(*double.script(n, body, tries))
                finally:
                    with double.lock:
                        double.in_flight -= 1

            def _reply(self, kind: str, text: str) -> None:
                if kind == "timeout":
                    time.sleep(0.6)  # past the client's timeout
                    return
                if kind == "slow":
                    time.sleep(0.05)  # long enough for concurrent requests to overlap
                    kind = "ok"
                if kind == "500":
                    payload, status = b'{"error": "overloaded"}', 500
                elif kind == "malformed":
                    payload, status = b'{"choices": [', 200
                else:
                    usage = {"prompt_tokens": 10, "completion_tokens": 2}
                    reply = {"choices": [{"message": {"content": text}}], "usage": usage}
                    payload, status = json.dumps(reply).encode(), 200
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(payload)))
                self.end_headers()
                self.wfile.write(payload)

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/v1"

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def faulty():
    servers = []

    def start(script):
        servers.append(FaultyServer(script))
        return servers[-1]

    yield start
    for server in servers:
        server.close()


def _openai(url: str, **kw) -> Teacher:
    cfg = {"kind": "openai", "base_url": url, "model": "double", "timeout_s": 0.3, "backoff_s": 0.0, **kw}
    return make_teacher(cfg)


def test_each_transient_fault_ends_in_a_retry(faulty):
    faults = ["500", "malformed", "timeout"]
    server = faulty(lambda n, body, tries: (faults[n], "") if n < 3 else ("ok", "put a mug in coffeemachine"))
    teacher = _openai(server.url, max_retries=3, api_key="sk-secret-123")
    reply = teacher.complete(REQUEST)
    assert reply.text == "put a mug in coffeemachine" and (reply.prompt_tokens, reply.completion_tokens) == (10, 2)
    assert len(server.requests) == 4
    assert all(auth == "Bearer sk-secret-123" for _, auth in server.requests)
    assert server.requests[0][0]["max_tokens"] == 4 and server.requests[0][0]["model"] == "double"


def test_retries_spent_is_a_teacher_error(faulty):
    server = faulty(lambda n, body, tries: ("500", ""))
    with pytest.raises(TeacherError, match="gave up after 3 tries"):
        _openai(server.url, max_retries=2).complete(REQUEST)
    assert len(server.requests) == 3


def test_api_key_never_reaches_logs_or_manifests(monkeypatch):
    monkeypatch.setenv("DEDER_TEACHER_API_KEY", "sk-from-env-456")
    cfg = TeacherConfig(kind="openai", base_url="http://127.0.0.1:1/v1", model="m")
    assert cfg.resolved_api_key() == "sk-from-env-456"
    assert "sk-from-env" not in repr(cfg) and "sk-from-env" not in json.dumps(cfg.public())
    assert "sk-from-env" not in json.dumps(make_teacher(cfg).identity)
    with pytest.raises(ValueError, match="teacher.kind"):
        TeacherConfig(kind="gpt")
    with pytest.raises(ValueError, match="unknown teacher config keys"):
        TeacherConfig.from_dict({"kind": "openai", "temprature": 1})


def test_cache_keys_follow_prompt_and_settings(tmp_path):
    class Echo(Teacher):
        kind, calls = "echo", 0

        @property
        def identity(self):
            return {"kind": "echo"}

        def complete(self, request):
            Echo.calls += 1
            return TeacherReply(text=request.messages[-1]["content"].upper(), completion_tokens=1)

    cache = CallCache(tmp_path / "c.sqlite")
    cached = CachedTeacher(Echo(), cache)
    assert cached.complete(REQUEST).text == "HI"
    assert cached.complete(REQUEST).cached and Echo.calls == 1
    other = TeacherRequest(messages=REQUEST.messages, max_new_tokens=5, purpose="query:goal")
    cached.complete(other)
    assert Echo.calls == 2 and cached.stats.calls == 2 and cached.stats.cache_hits == 1
    cache.close()
    # A new process sees the same replies.
    reopened = CachedTeacher(Echo(), CallCache(tmp_path / "c.sqlite"))
    assert reopened.complete(other).cached and Echo.calls == 2


def test_llm_critic_takes_the_majority_and_counts_no_answer_as_no():
    class Voter(Teacher):
        kind = "voter"

        def __init__(self, answers):
            self.answers = answers

        @property
        def identity(self):
            return {"kind": "voter"}

        def complete(self, request):
            return TeacherReply(text=self.answers[int(request.purpose.split(":")[1])])

    row = fixture_rows()[1]
    rationales = oracle_rationales(row)
    assert LLMCritic(Voter(["Yes.", "no", "yes, it can"]), votes=3).judge(row, rationales).accepted
    verdict = LLMCritic(Voter(["Yes", "maybe", "No"]), votes=3).judge(row, rationales)
    assert not verdict.accepted and verdict.votes == (True, None, False)


def test_faults_during_a_build_end_in_retry_or_recorded_rejection(tmp_path, faulty):
    """Every transition comes out exactly once; a rerun against a healthy server fills the gaps."""
    rows = fixture_rows()
    expert = write_rows(tmp_path / "dexp.jsonl", rows)
    broken_step = "Observation: You pick up the apple 1"  # transition 2's prompts always fail

    def answer(prompt: str) -> tuple[str, str]:
        return "ok", "Yes" if "yes or no" in prompt else "a rationale"

    def flaky(n, body, tries):
        prompt = body["messages"][-1]["content"]
        if broken_step in prompt:  # the last message is the current step (examples are earlier turns)
            return "500", ""
        # Every third distinct prompt fails once (malformed body or timeout), then succeeds on retry.
        if tries == 0 and len(prompt) % 3 == 0:
            return ("malformed", "") if len(prompt) % 2 else ("timeout", "")
        return answer(prompt)

    server = faulty(flaky)
    cfg = {"kind": "openai", "base_url": server.url, "model": "double", "timeout_s": 0.3, "backoff_s": 0.0,
           "max_retries": 2, "concurrency": 3}
    config = {"critic": "llm", "k": 1, "max_retries": 1}
    out = build_rationale_dataset(expert, tmp_path / "rtn", cfg, config, encoder="lexical", progress=False)
    accepted = [json.loads(x) for x in out.read_text().splitlines()]
    rejected = [json.loads(x) for x in (tmp_path / "rtn" / "rejected.jsonl").read_text().splitlines()]
    ids = [(r["task_id"], r["episode"], r["step"]) for r in accepted + rejected]
    assert sorted(ids) == sorted((r["task_id"], r["episode"], r["step"]) for r in rows)  # none lost or doubled
    assert [r["step"] for r in rejected] == [2] and rejected[0]["reason"].startswith("teacher error")
    assert all(len(r["rationales"]) == 7 for r in accepted)
    summary = json.loads((tmp_path / "rtn" / "manifest.json").read_text())["summary"]
    assert summary["errors"] >= 1 and summary["accepted"] == 6
    retried = [body for body, _ in server.requests if len(body["messages"][-1]["content"]) % 3 == 0]
    assert len(retried) > len({json.dumps(b, sort_keys=True) for b in retried})  # faults were retried

    healthy = faulty(lambda n, body, tries: answer(body["messages"][-1]["content"]))
    cfg["base_url"] = healthy.url  # same model name: the cache still applies
    build_rationale_dataset(expert, tmp_path / "rtn", cfg, config, encoder="lexical", progress=False)
    summary = json.loads((tmp_path / "rtn" / "manifest.json").read_text())["summary"]
    assert summary["accepted"] == 7 and summary["rejected"] == 0
    assert len(healthy.requests) == summary["calls"] and summary["cache_hits"] > 0
    # Transitions before the failed one were answered from the cache; the failed one was asked again
    # (later ones may be re-asked too: D_Rtn grew by the failed transition, so their examples changed).
    current = [body["messages"][-1]["content"] for body, _ in healthy.requests]
    assert any(broken_step in c for c in current)
    assert not any(rows[0]["observation"][:40] in c or rows[1]["observation"][:40] in c for c in current)


def test_waves_run_transitions_concurrently_and_keep_every_row_once(tmp_path, faulty):
    rows = fixture_rows()
    expert = write_rows(tmp_path / "dexp.jsonl", rows)
    server = faulty(lambda n, body, tries: ("slow", "Yes" if "yes or no" in body["messages"][-1]["content"] else "r"))
    cfg = {"kind": "openai", "base_url": server.url, "model": "double", "timeout_s": 5, "concurrency": 4}
    config = {"critic": "llm", "k": 1, "max_retries": 0, "wave": 3}
    out = build_rationale_dataset(expert, tmp_path / "a", cfg, config, encoder="lexical", progress=False)
    assert [json.loads(x)["step"] for x in out.read_text().splitlines()] == list(range(len(rows)))
    assert 1 < server.max_in_flight <= 4  # concurrent, and bounded by teacher.concurrency
    again = build_rationale_dataset(expert, tmp_path / "b", cfg, config, cache_dir=tmp_path / "a",
                                    encoder="lexical", progress=False)
    assert again.read_bytes() == out.read_bytes()  # same wave width, same prompts: all from the cache
    assert json.loads((tmp_path / "b" / "manifest.json").read_text())["summary"]["calls"] == 0


def test_misconfigured_teachers_fail_with_clear_errors(tmp_path, monkeypatch):
    from deder_training.teachers.local_teacher import _model_location, smollm2_gguf_path

    assert smollm2_gguf_path().name == "SmolLM2-135M-Instruct.Q4_1.gguf"  # found without importing it
    with pytest.raises(FileNotFoundError, match="GGUF file not found"):
        _model_location(str(tmp_path / "missing.gguf"))
    with pytest.raises(FileNotFoundError, match="neither a .gguf file nor a model directory"):
        _model_location(str(tmp_path))
    monkeypatch.delenv("DEDER_TEACHER_MODEL", raising=False)
    monkeypatch.delenv("OPENAI_MODEL", raising=False)
    with pytest.raises(ValueError, match="needs a model name"):
        make_teacher({"kind": "openai", "base_url": "http://127.0.0.1:1/v1"})
    monkeypatch.setenv("OPENAI_MODEL", "from-env")  # the environment names it when the config does not
    assert make_teacher({"kind": "openai", "base_url": "http://127.0.0.1:1/v1"}).config.model == "from-env"
    monkeypatch.delenv("OPENAI_MODEL")
    monkeypatch.delenv("DEDER_TEACHER_BASE_URL", raising=False)
    monkeypatch.delenv("OPENAI_BASE_URL", raising=False)
    with pytest.raises(ValueError, match="needs a base URL"):
        make_teacher({"kind": "openai", "model": "m"})
