"""Algorithm 2, rationale dataset construction: for each transition of D_exp retrieve examples, ask the
m queries in order (eq. 1), let the critic judge (eq. 2), retry with new examples on rejection."""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from deder_training.rationales.config import RationaleConfig
from deder_training.rationales.critic import Critic, Verdict
from deder_training.rationales.dataset_io import transition_id
from deder_training.rationales.queries import QUERY_NAMES, clean_answer, query_messages
from deder_training.rationales.retriever import ExampleRetriever
from deder_training.rationales.seed_examples import SEED_EXAMPLES
from deder_training.teachers.base import Teacher, TeacherError, TeacherRequest

log = logging.getLogger(__name__)


@dataclass
class Outcome:
    """What happened to one transition."""

    accepted: bool
    rationales: list[str]
    retries: int
    reason: str
    examples: list[str] = field(default_factory=list)


@dataclass
class BuildCounts:
    """Counters of one construction run (teacher costs are counted by the CachedTeacher)."""

    transitions: int = 0
    accepted: int = 0
    rejected: int = 0
    retries: int = 0
    rejected_by: Counter = field(default_factory=Counter)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        rate = self.accepted / self.transitions if self.transitions else 0.0
        return {"transitions": self.transitions, "accepted": self.accepted, "rejected": self.rejected,
                "acceptance_rate": round(rate, 4), "retries": self.retries,
                "rejected_by": dict(sorted(self.rejected_by.items()))}


def teacher_label(teacher: Teacher) -> str:
    """The ``teacher`` field of each D_Rtn row: the kind, plus the model for LLM teachers."""
    model = teacher.identity.get("model")
    return teacher.kind if teacher.kind == "oracle" or not model else f"{teacher.kind}:{model}"


class TeacherUnavailable(RuntimeError):
    """The circuit breaker tripped: so many transitions in a row failed in the teacher that the endpoint
    is unusable; stopping beats rejecting the rest of D_exp one timeout at a time."""


class RationaleBuilder:
    """Turns transitions into rationale sets one at a time; D_Rtn (the example pool) grows as it goes."""

    def __init__(self, teacher: Teacher, critic: Critic, config: RationaleConfig,
                 retriever: ExampleRetriever | None, max_new_tokens: int = 24) -> None:
        self.teacher = teacher
        self.critic = critic
        self.config = config
        self.retriever = retriever
        self.max_new_tokens = max_new_tokens
        self.counts = BuildCounts()
        self.consecutive_failures = 0  # transitions in a row that ended in a teacher error (the breaker)
        # Few-shot (Table 2 ablation): one fixed example set for every transition, as in CoT prompting.
        self._fixed = list(SEED_EXAMPLES[: config.k])

    def _examples(self, row: Mapping[str, Any], attempt: int, tried: set[int]) -> tuple[list[Mapping], list[int]]:
        if self.config.mode == "few-shot":
            return self._fixed, []
        if self.retriever is None:
            return [], []  # the oracle answers from ground truth; examples would be embedded for nothing
        idx = self.retriever.retrieve(
            row, self.config.k, attempt=attempt, seed=f"{self.config.seed}:{transition_id(row)}", exclude=tried
        )
        return self.retriever.get(idx), idx

    def _ask(self, examples: list[Mapping], row: Mapping[str, Any], attempt: int) -> list[str]:
        """Eq. 1: r_l = Φ_LLM(C_k, τ, {r_j}_{j<l}, q_l) for l = 1..m, in order."""
        rationales: list[str] = []
        temperature = 0.0 if attempt == 0 else self.config.retry_temperature
        for index, name in enumerate(QUERY_NAMES):
            request = TeacherRequest(
                messages=query_messages(examples, row, rationales, index),
                max_new_tokens=self.max_new_tokens,
                temperature=temperature,
                seed=self.config.seed + attempt,
                purpose=f"query:{name}",
                context={"row": row},
            )
            rationales.append(clean_answer(self.teacher.complete(request).text))
        return rationales

    def annotate(self, row: Mapping[str, Any]) -> Outcome:
        """Algorithm 2's inner loop for one transition; teacher failures end in a recorded rejection."""
        single = self.config.mode == "few-shot" or self.teacher.deterministic
        attempts = 1 if single else 1 + self.config.max_retries
        tried: set[int] = set()
        verdict = Verdict(False, "not attempted")
        rationales: list[str] = []
        for attempt in range(attempts):
            examples, idx = self._examples(row, attempt, tried)
            tried.update(idx)
            names = [transition_id(e) for e in examples]
            try:
                rationales = self._ask(examples, row, attempt)
                verdict = self.critic.judge(row, rationales)
            except TeacherError as err:
                # A teacher that has given up (its own transport retries spent) will not do better now.
                return Outcome(False, rationales, attempt, f"teacher error: {err}", names)
            if verdict.accepted:
                return Outcome(True, rationales, attempt, verdict.reason, names)
            log.debug("%s attempt %d rejected: %s", transition_id(row), attempt, verdict.reason)
        return Outcome(False, rationales, attempts - 1, f"critic: {verdict.reason}", [])

    def process(self, row: dict[str, Any]) -> tuple[dict[str, Any], bool]:
        """Annotate one row; returns the output row (for D_Rtn or rejected.jsonl) and whether it was accepted."""
        return self.process_wave([row])[0]

    def process_wave(self, rows: list[dict[str, Any]]) -> list[tuple[dict[str, Any], bool]]:
        """Annotate rows concurrently against D_Rtn as it is now, then record them in input order.

        A wave of one is Algorithm 2 exactly; a wider wave trades example freshness for throughput
        and stays deterministic for a fixed width (every row of a wave sees the same pool).
        """
        if len(rows) <= 1:
            outcomes = [self.annotate(row) for row in rows]
        else:
            with ThreadPoolExecutor(max_workers=len(rows)) as pool:
                outcomes = list(pool.map(self.annotate, rows))
        return [self._record(row, outcome) for row, outcome in zip(rows, outcomes, strict=True)]

    def _record(self, row: dict[str, Any], outcome: Outcome) -> tuple[dict[str, Any], bool]:
        failed = not outcome.accepted and outcome.reason.startswith("teacher error")
        self.consecutive_failures = self.consecutive_failures + 1 if failed else 0
        limit = self.config.max_consecutive_failures
        if failed and limit and self.consecutive_failures >= limit:
            raise TeacherUnavailable(
                f"teacher {self.teacher.describe()} failed {self.consecutive_failures} transitions in a row, "
                f"the last with: {outcome.reason.removeprefix('teacher error: ')}; {self.counts.accepted} accepted "
                "so far (every reply received stays in the call cache, so a rerun does not ask again). Check "
                "that the endpoint is up and serves the model, or raise --max-consecutive-failures")
        self.counts.transitions += 1
        self.counts.retries += outcome.retries
        out = {**row, "rationales": outcome.rationales, "teacher": teacher_label(self.teacher),
               "retries": outcome.retries}
        if outcome.accepted:
            self.counts.accepted += 1
            if self.retriever is not None:
                # The accepted tuple c = (o, a, h, R) joins D_Rtn and can be retrieved from now on.
                self.retriever.add(out)
        else:
            self.counts.rejected += 1
            self.counts.rejected_by[outcome.reason.split(":", 1)[0]] += 1
            out["reason"] = outcome.reason
        return out, outcome.accepted

    def reject_invalid(self, reason: str) -> dict[str, Any]:
        """Count an unreadable D_exp line; the returned record goes to rejected.jsonl."""
        self.counts.transitions += 1
        self.counts.rejected += 1
        self.counts.rejected_by["invalid input"] += 1
        return {"reason": f"invalid input: {reason}"}
