"""Teacher configuration: one dataclass for the three kinds, read from a dict, YAML or the environment."""

from __future__ import annotations

import os
from dataclasses import dataclass, fields
from typing import Any

TEACHER_KINDS = ("oracle", "local", "openai")


@dataclass
class TeacherConfig:
    """Which teacher answers the queries, and how it is reached."""

    kind: str = "oracle"
    """``oracle`` (simulator ground truth, not an LLM), ``local`` (transformers LM) or ``openai`` (HTTP)."""
    model: str = ""
    """openai: the served model name ("" = $DEDER_TEACHER_MODEL or $OPENAI_MODEL). local: a model
    directory or ``.gguf`` file ("" = SmolLM2-135M GGUF)."""
    base_url: str = ""
    """openai: the endpoint root, e.g. ``http://127.0.0.1:8000/v1``
    ("" = $DEDER_TEACHER_BASE_URL or $OPENAI_BASE_URL)."""
    api_key: str = ""
    """openai: the key ("" = $DEDER_TEACHER_API_KEY or $OPENAI_API_KEY); never logged or written out."""
    timeout_s: float = 60.0
    """openai: per-request timeout in seconds."""
    max_retries: int = 4
    """openai: transport retries (timeouts, 5xx, 429, malformed bodies) before the call fails."""
    backoff_s: float = 1.0
    """openai: first retry delay; doubled each retry, with jitter."""
    concurrency: int = 4
    """openai: most requests in flight at once (local and oracle always use 1)."""
    max_new_tokens: int = 24
    """Longest rationale an LLM teacher may write, in tokens."""
    critic_max_new_tokens: int = 4
    """Longest critic answer in tokens (only yes/no is read)."""
    threads: int = 1
    """local: torch CPU threads."""
    device: str = "cpu"
    """local: torch device."""

    def __post_init__(self) -> None:
        if self.kind not in TEACHER_KINDS:
            raise ValueError(f"teacher.kind must be one of {TEACHER_KINDS}, got {self.kind!r}")
        for name in ("max_retries",):
            if getattr(self, name) < 0:
                raise ValueError(f"teacher.{name} must be >= 0, got {getattr(self, name)}")
        for name in ("concurrency", "max_new_tokens", "critic_max_new_tokens", "threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"teacher.{name} must be >= 1, got {getattr(self, name)}")
        if self.timeout_s <= 0 or self.backoff_s < 0:
            raise ValueError(
                f"teacher.timeout_s must be > 0 and backoff_s >= 0, got {self.timeout_s}, {self.backoff_s}"
            )

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> TeacherConfig:
        """Build from a mapping; unknown keys are an error naming the valid ones."""
        data = dict(data or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown teacher config keys {unknown}; valid keys are {sorted(known)}")
        return cls(**data)

    def resolved_base_url(self) -> str:
        """The endpoint root without a trailing slash, from config or environment."""
        url = self.base_url or os.environ.get("DEDER_TEACHER_BASE_URL") or os.environ.get("OPENAI_BASE_URL", "")
        if not url:
            raise ValueError("openai teacher needs a base URL: set teacher.base_url (--base-url, or "
                             "--teacher-base-url for the pipeline), $DEDER_TEACHER_BASE_URL or $OPENAI_BASE_URL")
        return url.rstrip("/")

    def resolved_model(self) -> str:
        """openai: the served model name from config or environment."""
        model = self.model or os.environ.get("DEDER_TEACHER_MODEL") or os.environ.get("OPENAI_MODEL", "")
        if not model:
            raise ValueError("openai teacher needs a model name (the served one, see GET /v1/models): set "
                             "teacher.model (--teacher-model), $DEDER_TEACHER_MODEL or $OPENAI_MODEL")
        return model

    def resolved_api_key(self) -> str:
        """The API key from config or environment ("" when the server needs none)."""
        return self.api_key or os.environ.get("DEDER_TEACHER_API_KEY") or os.environ.get("OPENAI_API_KEY", "")

    def fingerprint(self) -> dict[str, Any]:
        """What decides the rationales this teacher writes: its kind, the model (openai: as resolved from
        the environment too) and its answer lengths; not how it is reached (URL, key, timeouts, retries,
        threads, device). An openai teacher's requests in flight (a wave) are part of it."""
        if self.kind == "oracle":
            return {"kind": "oracle"}
        out = {"kind": self.kind, "model": self.resolved_model() if self.kind == "openai" else self.model,
               "max_new_tokens": self.max_new_tokens, "critic_max_new_tokens": self.critic_max_new_tokens}
        if self.kind == "openai":
            out["wave"] = self.concurrency
        return out

    def public(self) -> dict[str, Any]:
        """The config as written to manifests and logs: the key is replaced by whether one is set."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["api_key"] = "<set>" if self.resolved_api_key() else ""
        return out

    def __repr__(self) -> str:
        # dataclass's repr would print the key; this one never does.
        return f"TeacherConfig({self.public()})"
