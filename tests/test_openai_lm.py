"""The language planners' LM over HTTP (``--lm openai:URL``): the real OpenAILM client against a real
server. ``transformers serve`` generates but returns no prompt logprobs, so scoring is tested against a
small test-only ``/v1/completions`` server (vLLM's echo + logprobs format) wrapping the real in-process
SmolLM2; ``transformers serve`` itself checks the refusal and generation."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from deder_training.compare import methods, row_harness
from deder_training.compare.openai_lm import LMError, OpenAILM, parse_spec

PROMPT = "A household robot plans one step at a time.\nTask: put a cold apple in the fridge.\nNext plan:"
PLANS = ["GotoLocation Fridge", "PickupObject Apple CounterTop", "CoolObject Apple Fridge", "End"]


def test_the_spec_names_the_endpoint_and_optionally_the_model() -> None:
    assert parse_spec("openai:http://127.0.0.1:8000/v1/") == ("http://127.0.0.1:8000/v1", "")
    assert parse_spec("openai:https://h/v1#org/model:q4") == ("https://h/v1", "org/model:q4")
    for bad in ("openai:127.0.0.1:8000", "http://h/v1"):
        with pytest.raises(ValueError, match="openai:"):
            parse_spec(bad)


class _Served:
    """A /v1/completions server over an in-process LocalLM: with ``logprobs`` on, echo and prompt token
    logprobs as vLLM returns them (plus the one generated token ``max_tokens: 1`` asks for); off, the
    fields are ignored as transformers serve ignores them. ``busy`` 503s are answered first."""

    def __init__(self, lm) -> None:
        self.lm, self.logprobs, self.busy, self.posts = lm, True, 0, 0
        self._lock = threading.Lock()
        served = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:
                pass

            def _send(self, status: int, payload: dict) -> None:
                body = json.dumps(payload).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:
                self._send(200, {"object": "list", "data": [{"id": served.lm.name, "object": "model"}]})

            def do_POST(self) -> None:
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                with served._lock:
                    served.posts += 1
                    if served.busy:
                        served.busy -= 1
                        return self._send(503, {"error": "busy"})
                    self._send(200, served.complete(body))

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/v1"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def complete(self, body: dict) -> dict:
        prompts = body["prompt"] if isinstance(body["prompt"], list) else [body["prompt"]]
        choices = []
        for i, prompt in enumerate(prompts):
            if self.logprobs and body.get("echo") and body.get("logprobs") is not None:
                choices.append({"index": i, "text": None, "logprobs": self._echo(prompt), "finish_reason": "length"})
                choices[-1]["text"] = "".join(choices[-1]["logprobs"]["tokens"])
            else:
                text = self.lm.generate(
                    prompt, max_new_tokens=body["max_tokens"], num_beams=1, stop=tuple(body.get("stop") or ())
                )[0]
                choices.append({"index": i, "text": text, "logprobs": None, "finish_reason": "stop"})
        return {"object": "text_completion", "model": self.lm.name, "choices": choices}

    def _echo(self, text: str) -> dict:
        torch, tokenizer = self.lm._torch, self.lm.tokenizer
        encoded = tokenizer(text, add_special_tokens=False, return_offsets_mapping=True)
        ids = encoded["input_ids"]
        with torch.no_grad():
            logp = self.lm.model(torch.tensor([ids])).logits[0].log_softmax(-1)  # (T, V)
        nxt = int(logp[-1].argmax())
        tokens = [text[a:b] for a, b in encoded["offset_mapping"]] + [tokenizer.decode([nxt])]
        values = [None] + [float(logp[k - 1, ids[k]]) for k in range(1, len(ids))] + [float(logp[-1, nxt])]
        offsets = [a for a, _ in encoded["offset_mapping"]] + [len(text)]
        return {"tokens": tokens, "token_logprobs": values, "text_offset": offsets, "top_logprobs": None}

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture(scope="module")
def smollm2(smollm2_lm):
    return smollm2_lm


@pytest.fixture
def served(smollm2):
    server = _Served(smollm2)
    yield server
    server.close()


@pytest.mark.slow
def test_scores_and_generation_over_http_equal_the_in_process_lm(served, smollm2) -> None:
    lm = OpenAILM(f"openai:{served.url}", sleep=lambda s: None)
    assert lm.name == smollm2.name  # the one served model, from GET /v1/models
    served.busy = 1  # a 503 first: retried as the openai teacher retries
    assert lm.score(PROMPT, PLANS) == pytest.approx(smollm2.score(PROMPT, PLANS), abs=1e-3)
    assert served.posts == 2
    assert lm.generate(PROMPT, max_new_tokens=12) == smollm2.generate(PROMPT, max_new_tokens=12, num_beams=1)


@pytest.mark.slow
def test_an_endpoint_without_logprobs_is_refused_for_the_rows_that_score(served, smollm2) -> None:
    from test_zsp import bank

    from deder_training.compare.llm_planner import LLMPlannerPolicy
    from deder_training.compare.zsp import ZSPPolicy
    from deder_training.data.expert_dataset import solvable_tasks
    from deder_training.evaluation.harness import evaluate

    lm = OpenAILM(f"openai:{served.url}#{smollm2.name}")
    tasks, _ = solvable_tasks(1, seed=5)
    zsp = ZSPPolicy(lm, bank())  # with logprobs ZSP plays over HTTP
    assert evaluate(lambda t, s: zsp, tasks, seeds=[0], max_steps=2).episodes[0].policy_errors == 0 and zsp.last_scores
    served.logprobs = False
    for row in ("saycan", "zsp"):
        with pytest.raises(LMError, match=f"row '{row}' needs log-probabilities.*saycan, zsp score plans"):
            row_harness.require_scores(methods.METHODS[row], lm)
    row_harness.require_scores(methods.METHODS["llm-planner"], lm)  # it only generates
    planner = LLMPlannerPolicy(lm, bank())
    episode = evaluate(lambda t, s: planner, tasks, seeds=[0], max_steps=2).episodes[0]
    assert episode.policy_errors == 0 and planner.replans >= 1


@pytest.mark.slow
def test_transformers_serve_generates_but_cannot_score(served_smollm2) -> None:
    base_url, model = served_smollm2
    lm = OpenAILM(f"openai:{base_url}#{model}")
    assert isinstance(lm.generate(PROMPT, max_new_tokens=8)[0], str)
    with pytest.raises(LMError, match="no log-probabilities.*transformers serve does not"):
        lm.score(PROMPT, PLANS)
