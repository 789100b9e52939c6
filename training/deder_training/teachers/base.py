"""The one teacher interface: a request (chat messages plus the transition they were built from) in,
a text reply out. LLM teachers read the messages; the oracle reads the transition's ground truth."""

from __future__ import annotations

import hashlib
import json
from abc import ABC, abstractmethod
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any


class TeacherError(RuntimeError):
    """A teacher call failed for good (retries spent, bad reply); the transition is rejected, not lost."""


@dataclass(frozen=True)
class TeacherRequest:
    """One call: what to ask, how to decode, and (for the oracle only) the structured context."""

    messages: tuple[dict[str, str], ...]
    """Chat messages ``{"role": ..., "content": ...}``; the full prompt an LLM teacher sees."""
    max_new_tokens: int = 32
    """Upper bound on generated tokens."""
    temperature: float = 0.0
    """0 means greedy decoding; retries use a positive value so a retry is not a replay."""
    seed: int = 0
    """Sampling seed, part of the cache key so a sampled reply is reproducible."""
    purpose: str = ""
    """``query:<name>`` or ``critic:<i>``: which question this is (the oracle answers from it)."""
    sample: int = 0
    """Which of a transition's sampled rationale sets this call belongs to (SCoTD); part of the cache key."""
    contrast: tuple[dict[str, str], ...] | None = None
    """Contrastive decoding (SCOTT): the same prompt with a perturbed plan; each token is chosen by
    log p(t | messages) - contrast_weight * log p(t | contrast). None: the teacher's own decoding."""
    contrast_weight: float = 1.0
    """The weight of ``contrast``'s log-probabilities."""
    context: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)
    """Structured transition (D_exp row, earlier rationales, plan); read by non-LLM teachers only."""

    def __post_init__(self) -> None:
        if self.max_new_tokens < 1:
            raise ValueError(f"max_new_tokens must be >= 1, got {self.max_new_tokens}")
        if self.temperature < 0:
            raise ValueError(f"temperature must be >= 0, got {self.temperature}")
        for i, message in enumerate(self.messages):
            if not isinstance(message, dict) or {"role", "content"} - set(message):
                raise ValueError(f"message {i} must be a dict with 'role' and 'content', got {message!r}")
        if self.sample < 0:
            raise ValueError(f"sample must be >= 0, got {self.sample}")


@dataclass(frozen=True)
class TeacherReply:
    """A teacher's answer and what it cost (tokens as the teacher counts them; 0 for the oracle)."""

    text: str
    prompt_tokens: int = 0
    completion_tokens: int = 0
    cached: bool = False


class Teacher(ABC):
    """A source of rationales. Subclasses set ``kind`` and implement ``complete``."""

    kind: str = "base"
    #: The most calls this teacher should have in flight at once (``complete_many``).
    concurrency: int = 1
    #: True when replies ignore the in-context examples and sampling, so a retry cannot change them.
    deterministic: bool = False
    #: True when the teacher decodes ``TeacherRequest.contrast`` (it needs the token log-probabilities).
    contrastive: bool = False

    @property
    @abstractmethod
    def identity(self) -> dict[str, Any]:
        """Everything that changes the replies (kind, model, decoding defaults); never a secret."""

    @abstractmethod
    def complete(self, request: TeacherRequest) -> TeacherReply:
        """Answer one request.

        Raises:
            TeacherError: the call failed after the teacher's own retries.
        """

    def cache_material(self, request: TeacherRequest) -> dict[str, Any]:
        """What a reply depends on besides ``identity``: by default the prompt and decoding settings
        (the sample index and the contrastive prompt only where set, so other keys stay as they were)."""
        material = {
            "messages": list(request.messages),
            "max_new_tokens": request.max_new_tokens,
            "temperature": request.temperature,
            "seed": request.seed if request.temperature > 0 else 0,
            "purpose": request.purpose,
        }
        if request.sample:
            material["sample"] = request.sample
        if request.contrast is not None:
            material["contrast"] = {"messages": list(request.contrast), "weight": request.contrast_weight}
        return material

    def cache_key(self, request: TeacherRequest) -> str:
        """sha256 of the teacher identity and the full request: the disk cache's key."""
        blob = json.dumps(
            {"teacher": self.identity, "request": self.cache_material(request)},
            sort_keys=True,
            ensure_ascii=False,
            default=str,
        )
        return hashlib.sha256(blob.encode("utf-8")).hexdigest()

    def complete_many(self, requests: Sequence[TeacherRequest]) -> list[TeacherReply | TeacherError]:
        """Answer independent requests with at most ``concurrency`` in flight; errors are returned in place."""

        def one(request: TeacherRequest) -> TeacherReply | TeacherError:
            try:
                return self.complete(request)
            except TeacherError as err:
                return err

        if self.concurrency <= 1 or len(requests) <= 1:
            return [one(r) for r in requests]
        with ThreadPoolExecutor(max_workers=min(self.concurrency, len(requests))) as pool:
            return list(pool.map(one, requests))

    def close(self) -> None:  # noqa: B027 - a default that holds nothing, not abstract
        """Release resources (sessions, models); the default holds none."""

    def describe(self) -> str:
        """One line naming the teacher for logs and reports."""
        return f"{self.kind}: {json.dumps(self.identity, sort_keys=True)}"
