"""A teacher behind any OpenAI-compatible ``/chat/completions`` endpoint (vLLM, Ollama, llama.cpp
server, ``transformers serve``, hosted APIs), with timeouts, retries with backoff and bounded concurrency."""

from __future__ import annotations

import json
import logging
import random
import threading
import time
from typing import Any

import requests

from deder_training.teachers.base import Teacher, TeacherError, TeacherReply, TeacherRequest
from deder_training.teachers.teacher_config import TeacherConfig

log = logging.getLogger(__name__)

# 429 and 5xx are the server saying "not now"; other 4xx mean the request itself is wrong.
RETRYABLE_STATUS = frozenset({408, 409, 425, 429, 500, 502, 503, 504})


class _Retryable(Exception):
    """A transient failure worth another try."""


class OpenAITeacher(Teacher):
    """Chat completions over HTTP; the API key goes in the Authorization header and nowhere else."""

    kind = "openai"

    def __init__(self, config: TeacherConfig, sleep=time.sleep) -> None:
        from dataclasses import replace  # noqa: PLC0415

        self.config = config = replace(config, model=config.resolved_model())
        self.base_url = config.resolved_base_url()
        self._api_key = config.resolved_api_key()
        self.concurrency = config.concurrency
        self._gate = threading.BoundedSemaphore(config.concurrency)
        self._local = threading.local()
        self._sleep = sleep
        self._jitter = random.Random(0)

    @property
    def identity(self) -> dict[str, Any]:
        # The URL is left out on purpose: the same model behind another host gives the same replies.
        return {"kind": self.kind, "model": self.config.model}

    def _session(self) -> requests.Session:
        # requests.Session is not documented as thread-safe; one per worker thread.
        session = getattr(self._local, "session", None)
        if session is None:
            session = requests.Session()
            if self._api_key:
                session.headers["Authorization"] = f"Bearer {self._api_key}"
            self._local.session = session
        return session

    def _body(self, request: TeacherRequest) -> dict[str, Any]:
        body: dict[str, Any] = {
            "model": self.config.model,
            "messages": list(request.messages),
            "max_tokens": request.max_new_tokens,
            "temperature": request.temperature,
            "stream": False,
        }
        if request.temperature > 0:
            body["seed"] = request.seed
        return body

    def _post_once(self, request: TeacherRequest) -> TeacherReply:
        url = f"{self.base_url}/chat/completions"
        try:
            response = self._session().post(url, json=self._body(request), timeout=self.config.timeout_s)
        except (requests.Timeout, requests.ConnectionError) as err:
            raise _Retryable(f"{type(err).__name__} talking to {url}") from err
        if response.status_code in RETRYABLE_STATUS:
            raise _Retryable(f"HTTP {response.status_code} from {url}")
        if response.status_code != 200:
            raise TeacherError(f"HTTP {response.status_code} from {url}: {response.text[:200]!r}")
        return parse_chat_reply(response.text, url)

    def complete(self, request: TeacherRequest) -> TeacherReply:
        delay = self.config.backoff_s
        last = ""
        with self._gate:
            for attempt in range(self.config.max_retries + 1):
                try:
                    return self._post_once(request)
                except _Retryable as err:
                    last = str(err)
                    if attempt == self.config.max_retries:
                        break
                    log.warning("openai teacher: %s; retry %d/%d", last, attempt + 1, self.config.max_retries)
                    self._sleep(delay * (1.0 + 0.25 * self._jitter.random()))
                    delay *= 2
        raise TeacherError(f"openai teacher gave up after {self.config.max_retries + 1} tries: {last}")

    def close(self) -> None:
        session = getattr(self._local, "session", None)
        if session is not None:
            session.close()


def parse_chat_reply(body: str, url: str = "") -> TeacherReply:
    """Read the text and token usage out of a chat-completions body; malformed bodies are retryable."""
    try:
        data = json.loads(body)
        content = data["choices"][0]["message"]["content"]
    except (json.JSONDecodeError, KeyError, IndexError, TypeError) as err:
        raise _Retryable(f"malformed chat-completions body from {url}: {body[:120]!r}") from err
    if content is None:
        content = ""
    if not isinstance(content, str):
        raise _Retryable(f"chat-completions content is {type(content).__name__}, expected str")
    usage = data.get("usage") or {}
    return TeacherReply(
        text=content,
        prompt_tokens=int(usage.get("prompt_tokens") or 0),
        completion_tokens=int(usage.get("completion_tokens") or 0),
    )
