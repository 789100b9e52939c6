"""The self-critic of eq. 2: does the rationale set R lead to the expert plan a? An LLM critic votes
over several phrasings of q_cri; the rule critic checks that R names a's action type and arguments."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from deder_training.rationales.queries import QUERY_NAMES, critic_messages, parse_yes_no
from deder_training.teachers.base import Teacher, TeacherError, TeacherReply, TeacherRequest

CRITIC_KINDS = ("rule", "llm", "rule+llm", "none")
TARGET_SLOT = QUERY_NAMES.index("target")
ACTION_SLOT = QUERY_NAMES.index("next_action_type")
# Plain-English names an LLM uses for the Table A.6 action types, besides the type itself.
ACTION_WORDS: dict[str, tuple[str, ...]] = {
    "GotoLocation": ("go to", "goto", "walk to", "move to", "navigate"),
    "PickupObject": ("pick up", "pickup", "take", "grab"),
    "PutObject": ("put", "place"),
    "OpenObject": ("open",),
    "CloseObject": ("close",),
    "ToggleObject": ("toggle", "turn on", "switch on"),
    "SliceObject": ("slice", "cut"),
    "HeatObject": ("heat", "warm"),
    "CoolObject": ("cool", "chill"),
    "CleanObject": ("clean", "wash", "rinse"),
    "End": ("end", "done", "finish", "stop"),
}


@dataclass(frozen=True)
class Verdict:
    """The critic's decision, with why and, for an LLM critic, the votes."""

    accepted: bool
    reason: str = ""
    votes: tuple[bool | None, ...] = field(default_factory=tuple)


class Critic(Protocol):
    """What the construction loop needs from a critic."""

    name: str

    def judge(self, row: Mapping[str, Any], rationales: Sequence[str]) -> Verdict:
        """Accept or reject R for the row's plan."""
        ...


def _squash(text: str) -> str:
    return re.sub(r"[^a-z0-9]", "", text.lower())


def names_action(text: str, action: str) -> bool:
    """True when ``text`` names the action type (``PickupObject``, or ``pick up``, ``take``, ...)."""
    if _squash(action) in _squash(text):
        return True
    low = f" {' '.join(re.findall(r'[a-z]+', text.lower()))} "
    return any(f" {word} " in low for word in ACTION_WORDS.get(action, ()))


class RuleCritic:
    """Deterministic check: no empty rationale, the action slot names a's type, the target slot a's arguments."""

    name = "rule"

    def judge(self, row: Mapping[str, Any], rationales: Sequence[str]) -> Verdict:
        if len(rationales) != len(QUERY_NAMES):
            return Verdict(False, f"expected {len(QUERY_NAMES)} rationales, got {len(rationales)}")
        for name, text in zip(QUERY_NAMES, rationales, strict=True):
            if not str(text).strip():
                return Verdict(False, f"empty {name} rationale")
        words = str(row["plan"]).split()
        if not words:
            return Verdict(False, "empty plan")
        action, args = words[0], words[1:]
        if not names_action(rationales[ACTION_SLOT], action):
            return Verdict(False, f"next_action_type {rationales[ACTION_SLOT]!r} does not name {action!r}")
        target = _squash(rationales[TARGET_SLOT])
        missing = [a for a in args if _squash(a) not in target]
        if missing:
            return Verdict(False, f"target {rationales[TARGET_SLOT]!r} does not name {missing}")
        return Verdict(True, "rule: action type and arguments named")


class LLMCritic:
    """q_cri asked in ``votes`` phrasings; accepted on a strict majority of yes (no answer counts as no)."""

    name = "llm"

    def __init__(self, teacher: Teacher, votes: int = 3, max_new_tokens: int = 4) -> None:
        if votes < 1:
            raise ValueError(f"critic votes must be >= 1, got {votes}")
        self.teacher = teacher
        self.votes = votes
        self.max_new_tokens = max_new_tokens

    def judge(self, row: Mapping[str, Any], rationales: Sequence[str]) -> Verdict:
        plan = str(row["plan"])
        requests = [
            TeacherRequest(
                messages=critic_messages(rationales, plan, i),
                max_new_tokens=self.max_new_tokens,
                purpose=f"critic:{i}",
                context={"row": row, "rationales": list(rationales)},
            )
            for i in range(self.votes)
        ]
        replies = self.teacher.complete_many(requests)
        for reply in replies:
            if isinstance(reply, TeacherError):
                raise reply  # the caller records the transition as rejected by a teacher error
        votes = tuple(parse_yes_no(r.text) for r in replies if isinstance(r, TeacherReply))
        yes = sum(v is True for v in votes)
        accepted = yes * 2 > len(votes)
        shown = "".join("y" if v else ("n" if v is False else "?") for v in votes)
        return Verdict(accepted, f"llm critic votes {shown} ({yes}/{len(votes)} yes)", votes)


class BothCritics:
    """The rule check first (free), then the LLM vote."""

    name = "rule+llm"

    def __init__(self, rule: RuleCritic, llm: LLMCritic) -> None:
        self.rule, self.llm = rule, llm

    def judge(self, row: Mapping[str, Any], rationales: Sequence[str]) -> Verdict:
        verdict = self.rule.judge(row, rationales)
        return verdict if not verdict.accepted else self.llm.judge(row, rationales)


class NoCritic:
    """Few-shot mode (paper Table 2 ablation): every rationale set is kept."""

    name = "none"

    def judge(self, row: Mapping[str, Any], rationales: Sequence[str]) -> Verdict:
        return Verdict(True, "no critic (few-shot)")


def make_critic(kind: str, teacher: Teacher | None = None, votes: int = 3, max_new_tokens: int = 4) -> Critic:
    """The critic ``kind`` names; ``llm`` kinds ask ``teacher``."""
    if kind not in CRITIC_KINDS:
        raise ValueError(f"critic must be one of {CRITIC_KINDS}, got {kind!r}")
    if kind == "rule":
        return RuleCritic()
    if kind == "none":
        return NoCritic()
    if teacher is None:
        raise ValueError(f"critic {kind!r} needs a teacher LLM")
    llm = LLMCritic(teacher, votes=votes, max_new_tokens=max_new_tokens)
    return llm if kind == "llm" else BothCritics(RuleCritic(), llm)
