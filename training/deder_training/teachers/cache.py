"""The on-disk teacher call cache: every reply is stored under the hash of its full prompt and settings
before it is used, so an interrupted run resumes with nothing recomputed and a rerun costs no calls."""

from __future__ import annotations

import sqlite3
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from deder_training.teachers.base import Teacher, TeacherError, TeacherReply, TeacherRequest


class CallCache:
    """A sqlite table ``key -> reply``; each put is its own committed transaction (crash-safe)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # One connection shared by the worker threads, serialised by a lock (sqlite's own rule).
        self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
        self._lock = threading.Lock()
        with self._lock:
            self._db.execute("PRAGMA journal_mode=WAL")
            # WAL + NORMAL survives a killed process (what resume is for); only power loss can drop the
            # last replies, which a rerun then asks again. FULL would fsync every reply.
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.execute(
                "CREATE TABLE IF NOT EXISTS replies (key TEXT PRIMARY KEY, text TEXT NOT NULL, "
                "prompt_tokens INTEGER NOT NULL, completion_tokens INTEGER NOT NULL, created REAL NOT NULL)"
            )

    def get(self, key: str) -> TeacherReply | None:
        """The stored reply for ``key``, or None."""
        with self._lock:
            row = self._db.execute(
                "SELECT text, prompt_tokens, completion_tokens FROM replies WHERE key = ?", (key,)
            ).fetchone()
        if row is None:
            return None
        return TeacherReply(text=row[0], prompt_tokens=row[1], completion_tokens=row[2], cached=True)

    def put(self, key: str, reply: TeacherReply) -> None:
        """Store ``reply`` under ``key`` (first write wins: a reply never changes once used)."""
        with self._lock:
            self._db.execute(
                "INSERT OR IGNORE INTO replies VALUES (?, ?, ?, ?, ?)",
                (key, reply.text, reply.prompt_tokens, reply.completion_tokens, time.time()),
            )

    def __len__(self) -> int:
        with self._lock:
            return int(self._db.execute("SELECT COUNT(*) FROM replies").fetchone()[0])

    def close(self) -> None:
        """Close the database."""
        with self._lock:
            self._db.close()


@dataclass
class CallStats:
    """What the teacher cost in this run."""

    calls: int = 0
    """Requests the teacher really answered (not from the cache)."""
    cache_hits: int = 0
    errors: int = 0
    prompt_tokens: int = 0
    completion_tokens: int = 0
    teacher_seconds: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        out = asdict(self)
        out["teacher_seconds"] = round(self.teacher_seconds, 3)
        return out


class CachedTeacher(Teacher):
    """Wraps a teacher with the disk cache and counts calls, hits, tokens and time."""

    def __init__(self, inner: Teacher, cache: CallCache) -> None:
        self.inner = inner
        self.cache = cache
        self.kind = inner.kind
        self.concurrency = inner.concurrency
        self.deterministic = inner.deterministic
        self.contrastive = inner.contrastive
        self.stats = CallStats()
        self._lock = threading.Lock()

    @property
    def identity(self) -> dict[str, Any]:
        return self.inner.identity

    def cache_material(self, request: TeacherRequest) -> dict[str, Any]:
        return self.inner.cache_material(request)

    def complete(self, request: TeacherRequest) -> TeacherReply:
        key = self.inner.cache_key(request)
        hit = self.cache.get(key)
        if hit is not None:
            with self._lock:
                self.stats.cache_hits += 1
            return hit
        start = time.perf_counter()
        try:
            reply = self.inner.complete(request)
        except TeacherError:
            # Failures are never cached: a rerun asks again instead of replaying the failure.
            with self._lock:
                self.stats.errors += 1
            raise
        if not isinstance(reply, TeacherReply) or not isinstance(reply.text, str):
            raise TeacherError(f"{self.kind} teacher returned {type(reply).__name__}, expected TeacherReply")
        self.cache.put(key, reply)
        with self._lock:
            self.stats.calls += 1
            self.stats.prompt_tokens += reply.prompt_tokens
            self.stats.completion_tokens += reply.completion_tokens
            self.stats.teacher_seconds += time.perf_counter() - start
        return reply

    def complete_many(self, requests: Sequence[TeacherRequest]) -> list[TeacherReply | TeacherError]:
        return Teacher.complete_many(self, requests)

    def close(self) -> None:
        self.inner.close()

    def describe(self) -> str:
        return self.inner.describe()
