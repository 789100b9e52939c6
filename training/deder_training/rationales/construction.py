"""Algorithm 2, rationale dataset construction: for each transition of D_exp retrieve examples, ask the
m queries in order (eq. 1), let the critic judge (eq. 2), retry with new examples on rejection."""

from __future__ import annotations

import hashlib
import logging
from collections import Counter
from collections.abc import Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

from deder_training.rationales.critic import Critic, Verdict
from deder_training.rationales.dataset_io import transition_id
from deder_training.rationales.queries import QUERY_NAMES, clean_answer, query_messages
from deder_training.rationales.rationale_config import RationaleConfig
from deder_training.rationales.retriever import ExampleRetriever
from deder_training.rationales.seed_examples import SEED_EXAMPLES
from deder_training.teachers.base import Teacher, TeacherError, TeacherRequest

log = logging.getLogger(__name__)
#: Seeds of one transition's samples lie this far apart, so sample s's retries never reuse sample s+1's seeds.
SAMPLE_SEED_STRIDE = 1009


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


def perturbed_plans(rows: Iterable[Mapping[str, Any]], seed: int = 0) -> dict[str, str]:
    """A wrong but admissible plan per transition (SCOTT's perturbed answer): another plan the expert
    issues in the same episode, picked by a hash of ``seed`` and the transition; "" where the episode has
    no other plan (SCOTT's empty answer)."""
    rows = list(rows)
    plans: dict[tuple, set[str]] = {}
    for row in rows:
        plans.setdefault((row["task_id"], row["episode"]), set()).add(str(row["plan"]))
    out = {}
    for row in rows:
        others = sorted(plans[(row["task_id"], row["episode"])] - {str(row["plan"])})
        pick = int(hashlib.sha256(f"{seed}:{transition_id(row)}".encode()).hexdigest(), 16)
        out[transition_id(row)] = others[pick % len(others)] if others else ""
    return out


class TeacherUnavailable(RuntimeError):
    """The circuit breaker tripped: so many transitions in a row failed in the teacher that the endpoint
    is unusable; stopping beats rejecting the rest of D_exp one timeout at a time."""


class RationaleBuilder:
    """Turns transitions into rationale sets one at a time; D_Rtn (the example pool) grows as it goes."""

    def __init__(self, teacher: Teacher, critic: Critic, config: RationaleConfig,
                 retriever: ExampleRetriever | None, max_new_tokens: int = 24,
                 perturbed: Mapping[str, str] | None = None) -> None:
        if config.decoding == "contrastive" and not teacher.contrastive:
            raise ValueError(f"rationale decoding 'contrastive' needs the token log-probabilities of the teacher: "
                             f"the local teacher only, got the {teacher.kind} teacher (teacher.kind=local)")
        if teacher.deterministic and (config.samples > 1 or config.counterfactual):
            raise ValueError(f"rationale samples > 1 and counterfactual rows need an LLM teacher (teacher.kind=local "
                             f"or openai): the {teacher.kind} teacher answers from ground truth, not from the "
                             "prompt, so its samples and its rationales for another plan would be the expert's")
        if (config.decoding == "contrastive" or config.counterfactual) and perturbed is None:
            raise ValueError("contrastive decoding and counterfactual rows need the perturbed plans (perturbed_plans)")
        self.perturbed = dict(perturbed or {})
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

    def _ask(self, examples: list[Mapping], row: Mapping[str, Any], attempt: int, sample: int = 0,
             contrast: Mapping[str, Any] | None = None) -> list[str]:
        """Eq. 1: r_l = Φ_LLM(C_k, τ, {r_j}_{j<l}, q_l) for l = 1..m, in order (``contrast``: the row
        with the other plan, whose prompt contrastive decoding weighs against)."""
        rationales: list[str] = []
        temperature = self.config.temperature if attempt == 0 else self.config.retry_temperature
        for index, name in enumerate(QUERY_NAMES):
            request = TeacherRequest(
                messages=query_messages(examples, row, rationales, index),
                max_new_tokens=self.max_new_tokens,
                temperature=0.0 if contrast is not None else temperature,
                seed=self.config.seed + attempt + sample * SAMPLE_SEED_STRIDE,
                purpose=f"query:{name}",
                sample=sample,
                contrast=None if contrast is None else query_messages(examples, contrast, rationales, index),
                contrast_weight=self.config.contrast_weight,
                context={"row": row},
            )
            rationales.append(clean_answer(self.teacher.complete(request).text))
        return rationales

    def jobs(self, row: Mapping[str, Any]) -> list[tuple[dict[str, Any], int, dict[str, Any] | None]]:
        """What one transition asks for: ``(row, sample, contrast row)`` per sampled rationale set, and a
        counterfactual row (the perturbed plan, contrasted with the expert's) where configured."""
        contrastive = self.config.decoding == "contrastive"
        perturbed = self.perturbed.get(transition_id(row), "")
        other = {**row, "plan": perturbed} if contrastive else None
        out = [(dict(row), s, other) for s in range(self.config.samples)]
        if self.config.counterfactual and perturbed:
            out.append(({**row, "plan": perturbed, "counterfactual": True, "expert_plan": row["plan"]}, 0,
                        dict(row) if contrastive else None))
        return out

    def annotate(self, row: Mapping[str, Any], sample: int = 0, contrast: Mapping[str, Any] | None = None) -> Outcome:
        """Algorithm 2's inner loop for one transition (one sampled set of it); teacher failures end in a
        recorded rejection."""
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
                rationales = self._ask(examples, row, attempt, sample, contrast)
                verdict = self.critic.judge(row, rationales)
            except TeacherError as err:
                # A teacher that has given up (its own transport retries spent) will not do better now.
                return Outcome(False, rationales, attempt, f"teacher error: {err}", names)
            if verdict.accepted:
                return Outcome(True, rationales, attempt, verdict.reason, names)
            log.debug("%s attempt %d rejected: %s", transition_id(row), attempt, verdict.reason)
        return Outcome(False, rationales, attempts - 1, f"critic: {verdict.reason}", [])

    def process(self, row: dict[str, Any]) -> list[tuple[dict[str, Any], bool]]:
        """Annotate one row; returns its output rows (for D_Rtn or rejected.jsonl: one per sample, and its
        counterfactual row where configured), each with whether it was accepted."""
        return self.process_wave([row])[0]

    def process_wave(self, rows: list[dict[str, Any]]) -> list[list[tuple[dict[str, Any], bool]]]:
        """Annotate rows concurrently against D_Rtn as it is now, then record them in input order; one
        list of output rows per input row (``process``).

        A wave of one is Algorithm 2 exactly; a wider wave trades example freshness for throughput
        and stays deterministic for a fixed width (every row of a wave sees the same pool).
        """
        jobs = [(i, job) for i, row in enumerate(rows) for job in self.jobs(row)]
        if len(rows) <= 1:
            outcomes = [self.annotate(*job) for _, job in jobs]
        else:
            with ThreadPoolExecutor(max_workers=len(rows)) as pool:
                outcomes = list(pool.map(lambda item: self.annotate(*item[1]), jobs))
        out: list[list[tuple[dict[str, Any], bool]]] = [[] for _ in rows]
        for (i, (row, sample, _)), outcome in zip(jobs, outcomes, strict=True):
            out[i].append(self._record(row, outcome, sample))
        return out

    def _record(self, row: dict[str, Any], outcome: Outcome, sample: int = 0) -> tuple[dict[str, Any], bool]:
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
        if self.config.samples > 1:
            out["sample"] = sample
        if outcome.accepted:
            self.counts.accepted += 1
            if self.retriever is not None and not row.get("counterfactual"):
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
