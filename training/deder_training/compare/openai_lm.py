"""The language-planner rows' LM behind any OpenAI-compatible endpoint (``--lm openai:URL``), with the
interface of ``lm.LocalLM``: ``score`` (mean token log-probabilities of continuations) and ``generate``.

Scoring an arbitrary continuation needs the legacy ``/v1/completions`` with ``echo: true`` and
``logprobs``: the server returns the log-probability of every prompt token, and the continuation's are
read off by their character offsets. vLLM and llama.cpp's server support it; ``transformers serve`` does
not (it ignores ``echo`` and ``logprobs``), nor do hosted chat-only APIs. ``max_tokens`` is 1, as
lm-evaluation-harness sends it (some servers refuse 0); the one generated token lies past the text and is
not read. Generation is greedy (``temperature: 0``): beam search is not part of the OpenAI API.

Transport (timeouts, retries with backoff on 429/5xx and malformed bodies, the API key from
``$OPENAI_API_KEY``) is the openai teacher's (``teachers.openai_teacher``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import requests

from deder_training.compare.lm import MAX_NEW_TOKENS, NUM_BEAMS, _cut
from deder_training.teachers.base import TeacherError
from deder_training.teachers.openai_teacher import RETRYABLE_STATUS, OpenAITeacher, _Retryable
from deder_training.teachers.teacher_config import TeacherConfig

PREFIX = "openai:"
SCORE_BATCH = 16  # continuations per scoring request
#: The rows that score plans by their log-probability (the others only generate).
SCORING_ROWS = ("saycan", "zsp")


class LMError(RuntimeError):
    """The endpoint cannot do what a row needs, or gave up."""


class _BadRequest(LMError):
    """HTTP 4xx other than the retryable ones: the server refused the request as it is."""


class _Completions(OpenAITeacher):
    """The openai teacher's retry loop (``complete``) around one ``/completions`` request body."""

    def _post_once(self, request: dict[str, Any]) -> dict[str, Any]:
        url = f"{self.base_url}/completions"
        try:
            response = self._session().post(url, json=request, timeout=self.config.timeout_s)
        except (requests.Timeout, requests.ConnectionError) as err:
            raise _Retryable(f"{type(err).__name__} talking to {url}") from err
        if response.status_code in RETRYABLE_STATUS:
            raise _Retryable(f"HTTP {response.status_code} from {url}")
        if response.status_code != 200:
            error = _BadRequest if 400 <= response.status_code < 500 else TeacherError
            raise error(f"HTTP {response.status_code} from {url}: {response.text[:300]!r}")
        try:
            data = json.loads(response.text)
            choices = sorted(data["choices"], key=lambda c: c.get("index", 0))
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as err:
            raise _Retryable(f"malformed completions body from {url}: {response.text[:120]!r}") from err
        return {"choices": choices}


def parse_spec(spec: str) -> tuple[str, str]:
    """``openai:URL`` or ``openai:URL#MODEL`` -> (URL, MODEL or ""). The URL is the API root
    (``http://127.0.0.1:8000/v1``); without a model the server's only one is used."""
    if not spec.startswith(PREFIX):
        raise ValueError(f"expected {PREFIX}URL[#MODEL], got {spec!r}")
    url, _, model = spec[len(PREFIX) :].partition("#")
    if not url.startswith(("http://", "https://")):
        raise ValueError(f"--lm {spec!r}: expected {PREFIX}http(s)://HOST:PORT/v1[#MODEL]")
    return url.rstrip("/"), model


def served_model(url: str, api_key: str = "", timeout_s: float = 30.0) -> str:
    """The one model ``GET URL/models`` lists."""
    headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
    try:
        response = requests.get(f"{url}/models", headers=headers, timeout=timeout_s)
        names = [m["id"] for m in response.json()["data"]]
    except (requests.RequestException, ValueError, KeyError, TypeError) as err:
        raise LMError(f"could not list the models at {url}/models ({err}); name one: {PREFIX}{url}#MODEL") from err
    if len(names) != 1:
        raise LMError(f"{url} serves {len(names)} models {names}; name one: {PREFIX}{url}#MODEL")
    return names[0]


class OpenAILM:
    """``score`` and ``generate`` over an OpenAI-compatible ``/v1/completions``; ``name`` is the model."""

    def __init__(self, spec: str, timeout_s: float = 120.0, max_retries: int = 4, sleep=time.sleep) -> None:
        url, model = parse_spec(spec)
        config = TeacherConfig(
            kind="openai", base_url=url, model=model or "-", timeout_s=timeout_s, max_retries=max_retries, concurrency=1
        )
        model = model or served_model(url, config.resolved_api_key(), timeout_s)
        self.url, self.name = url, model
        self.score_batch = SCORE_BATCH
        self._http = _Completions(replace(config, model=model), sleep=sleep)

    def _post(self, body: dict[str, Any]) -> list[dict[str, Any]]:
        try:
            return self._http.complete({"model": self.name, **body})["choices"]
        except TeacherError as err:
            raise LMError(f"{self.url} ({self.name}): {err}") from err

    def score(self, prompt: str, continuations: Sequence[str]) -> list[float]:
        """Mean log p(token | prompt, earlier tokens) over each continuation's tokens (as LocalLM.score:
        the continuation follows the prompt after a space)."""
        scores: list[float] = []
        start = 0
        while start < len(continuations):
            texts = [f"{prompt} {c}" for c in continuations[start : start + self.score_batch]]
            start += len(texts)
            choices = self._echo(texts)
            if len(choices) != len(texts):
                raise LMError(f"{self.url} answered {len(choices)} choices for {len(texts)} prompts")
            scores += [
                self._mean_logprob(choice, text, len(prompt)) for choice, text in zip(choices, texts, strict=True)
            ]
        return scores

    def _echo(self, texts: list[str]) -> list[dict[str, Any]]:
        """The echoed choices of ``texts``, in one request while the server takes a list of prompts."""
        body = {"max_tokens": 1, "temperature": 0, "echo": True, "logprobs": 1}
        try:
            return self._post({**body, "prompt": texts if len(texts) > 1 else texts[0]})
        except _BadRequest:
            if len(texts) == 1:
                raise
            self.score_batch = 1  # one prompt per request from now on (transformers serve takes no list)
            return [c for text in texts for c in self._post({**body, "prompt": text})]

    def _mean_logprob(self, choice: dict[str, Any], text: str, start: int) -> float:
        logprobs = choice.get("logprobs") or {}
        tokens, values = logprobs.get("tokens"), logprobs.get("token_logprobs")
        if not tokens or not values or not str(choice.get("text", "")).startswith(text):
            raise LMError(
                f"{self.url} ({self.name}) returned no log-probabilities of the prompt for /v1/completions "
                f"with echo and logprobs; the rows {', '.join(SCORING_ROWS)} score plans by them and need "
                "a server that does (vLLM, llama.cpp server; transformers serve does not)"
            )
        offsets = logprobs.get("text_offset") or _offsets(tokens)
        picked = [
            v
            for tok, at, v in zip(tokens, offsets, values, strict=False)
            if at < len(text) and at + max(len(tok), 1) > start and v is not None
        ]
        if not picked:
            raise LMError(f"{self.url} returned no tokens for the continuation {text[start:]!r}")
        return sum(picked) / len(picked)

    def generate(
        self,
        prompt: str,
        max_new_tokens: int = MAX_NEW_TOKENS,
        num_beams: int = NUM_BEAMS,
        stop: Sequence[str] = ("\n",),
    ) -> list[str]:
        """The greedy continuation of ``prompt`` up to its first ``stop`` string (``num_beams`` is not
        sent: one continuation)."""
        body = {"prompt": prompt, "max_tokens": max_new_tokens, "temperature": 0}
        if stop:
            body["stop"] = list(stop)
        choices = self._post(body)
        return [_cut(str(choices[0].get("text") or ""), stop)] if choices else []


def _offsets(tokens: Sequence[str]) -> list[int]:
    """Character offsets of echoed tokens laid end to end (servers that send no ``text_offset``)."""
    out, at = [], 0
    for token in tokens:
        out.append(at)
        at += len(token)
    return out


def load_lm(model: str, threads: int = 1):
    """The LM of ``--lm``: ``openai:URL[#MODEL]`` over HTTP, else an in-process model (lm.LocalLM)."""
    if model.startswith(PREFIX):
        return OpenAILM(model)
    from deder_training.compare.lm import LocalLM

    return LocalLM(model, threads=threads)
