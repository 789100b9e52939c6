"""Teachers that answer the RL-specific queries: an OpenAI-compatible endpoint, a local transformers
LM (SmolLM2 GGUF by default) and the oracle annotator (simulator ground truth, not an LLM)."""

from __future__ import annotations

from deder_training.teachers.base import Teacher, TeacherError, TeacherReply, TeacherRequest
from deder_training.teachers.cache import CachedTeacher, CallCache, CallStats
from deder_training.teachers.teacher_config import TEACHER_KINDS, TeacherConfig

__all__ = [
    "TEACHER_KINDS",
    "CachedTeacher",
    "CallCache",
    "CallStats",
    "Teacher",
    "TeacherConfig",
    "TeacherError",
    "TeacherReply",
    "TeacherRequest",
    "make_teacher",
]


def make_teacher(config: TeacherConfig | dict | None = None) -> Teacher:
    """The teacher a config names (the oracle when none is given); heavy imports happen only here."""
    if not isinstance(config, TeacherConfig):
        config = TeacherConfig.from_dict(config)
    if config.kind == "oracle":
        from deder_training.teachers.oracle_teacher import OracleTeacher

        return OracleTeacher()
    if config.kind == "local":
        from deder_training.teachers.local_teacher import LocalTeacher

        return LocalTeacher(config)
    from deder_training.teachers.openai_teacher import OpenAITeacher

    return OpenAITeacher(config)
