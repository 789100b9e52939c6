"""``build_rationale_dataset``: D_exp JSONL in, D_Rtn JSONL + rejected.jsonl + manifest.json out, every
teacher call through the disk cache so an interrupted run resumes and a rerun costs no calls."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from deder_msgs_py.hashing import sha256_file
from deder_msgs_py.prompts import QUERIES, QUERY_NAMES
from tqdm import tqdm

from deder_training import __version__
from deder_training.rationales.construction import RationaleBuilder, perturbed_plans, teacher_label
from deder_training.rationales.critic import make_critic
from deder_training.rationales.dataset_io import JsonlWriter, read_expert_rows, write_json
from deder_training.rationales.rationale_config import RationaleConfig
from deder_training.rationales.retriever import ExampleRetriever
from deder_training.rationales.seed_examples import SEED_EXAMPLES, seed_examples_sha256
from deder_training.teachers import CachedTeacher, CallCache, Teacher, TeacherConfig, make_teacher
from deder_training.teachers.oracle_teacher import ORACLE_DESCRIPTION

log = logging.getLogger(__name__)
SCHEMA = "deder.rationales/1"
RATIONALES_FILE = "rationales.jsonl"
REJECTED_FILE = "rejected.jsonl"
MANIFEST_FILE = "manifest.json"
CACHE_FILE = "teacher_cache.sqlite"


def _teacher_record(teacher: Teacher, config: TeacherConfig) -> dict[str, Any]:
    what = ORACLE_DESCRIPTION if teacher.kind == "oracle" else f"LLM teacher ({teacher.kind})"
    return {"label": teacher_label(teacher), "kind": teacher.kind, "description": what,
            "identity": teacher.identity, "config": config.public()}


def build_rationale_dataset(
    expert_jsonl: str | Path,
    out_dir: str | Path,
    teacher_config: TeacherConfig | dict | None = None,
    config: RationaleConfig | dict | None = None,
    cache_dir: str | Path | None = None,
    teacher: Teacher | None = None,
    critic_teacher: Teacher | None = None,
    encoder: Any = None,
    progress: bool = True,
) -> Path:
    """Build D_Rtn from D_exp and return the path of ``rationales.jsonl`` (manifest.json beside it).

    Args:
        expert_jsonl: D_exp rows (docs/CONTRACTS.md); bad lines are counted into rejected.jsonl.
        out_dir: where rationales.jsonl, rejected.jsonl and manifest.json go.
        teacher_config: which teacher (default: the oracle annotator).
        config: construction settings (``RationaleConfig``).
        cache_dir: the teacher call cache folder (default ``out_dir``); share it to share calls.
        teacher, critic_teacher: already-built teachers to use instead of building from config.
        encoder: a sentence encoder instance for F (default: ``config.encoder`` by name).
        progress: show a tqdm bar.
    """
    started = time.perf_counter()
    if not isinstance(teacher_config, TeacherConfig):
        teacher_config = TeacherConfig.from_dict(teacher_config)
    if not isinstance(config, RationaleConfig):
        config = RationaleConfig.from_dict(config)
    expert_jsonl, out_dir = Path(expert_jsonl), Path(out_dir)
    if not expert_jsonl.is_file():
        raise FileNotFoundError(f"expert dataset not found: {expert_jsonl} (build it with `deder data build --out DIR`: DIR/expert/expert.jsonl)")
    out_dir.mkdir(parents=True, exist_ok=True)
    cache = CallCache(Path(cache_dir or out_dir) / CACHE_FILE)

    inner = teacher or make_teacher(teacher_config)
    cached = CachedTeacher(inner, cache)
    critic_kind = config.critic_for(inner.kind)
    critic_cached = cached
    if critic_kind in ("llm", "rule+llm") and (critic_teacher is not None or config.critic_teacher):
        critic_inner = critic_teacher or make_teacher(config.critic_teacher)
        critic_cached = CachedTeacher(critic_inner, cache)
    elif critic_kind in ("llm", "rule+llm") and inner.kind == "oracle":
        raise ValueError("an LLM critic needs an LLM: set critic_teacher, or use critic 'rule' with the oracle")
    critic = make_critic(critic_kind, critic_cached, votes=config.critic_votes,
                         max_new_tokens=teacher_config.critic_max_new_tokens)
    # F is needed only where examples reach a model: not for the oracle, not with few-shot's fixed set.
    retriever = None
    if config.mode == "deder" and not inner.deterministic:
        retriever = ExampleRetriever(encoder if encoder is not None else config.encoder, SEED_EXAMPLES)
    perturbed = None
    if config.decoding == "contrastive" or config.counterfactual:  # SCOTT: every transition's wrong plan
        perturbed = perturbed_plans((row for _, row, _ in read_expert_rows(expert_jsonl, False) if row is not None),
                                    seed=config.seed)
    builder = RationaleBuilder(cached, critic, config, retriever, max_new_tokens=teacher_config.max_new_tokens,
                               perturbed=perturbed)

    accepted_out = JsonlWriter(out_dir / RATIONALES_FILE)
    rejected_out = JsonlWriter(out_dir / REJECTED_FILE)
    bar = tqdm(desc=f"rationales ({teacher_label(inner)})", unit="tr", disable=not progress)
    pending: list[tuple[int, dict[str, Any] | None, str]] = []

    def flush() -> None:
        done = iter(builder.process_wave([row for _, row, _ in pending if row is not None]))
        for number, row, reason in pending:  # input order, bad lines included
            if row is None:
                rejected_out.write({**builder.reject_invalid(reason), "line": number})
            else:
                for out, ok in next(done):  # one per sample, and the counterfactual row where asked
                    (accepted_out if ok else rejected_out).write(out)
        # The postfix waits for update()'s refresh (at most every 0.1 s): refreshing on every row wrote
        # tens of thousands of bar lines into a pipeline's log with the fast oracle teacher.
        bar.set_postfix(acc=builder.counts.accepted, rej=builder.counts.rejected,
                        calls=cached.stats.calls, hits=cached.stats.cache_hits, refresh=False)
        bar.update(len(pending))
        pending.clear()

    try:
        for count, item in enumerate(read_expert_rows(expert_jsonl, inner.kind == "oracle")):
            if config.limit is not None and count >= config.limit:
                break
            pending.append(item)
            if len(pending) >= config.wave:
                flush()
        flush()
    except BaseException:
        # Whatever stopped us (crash, Ctrl-C), every finished call is already in the cache.
        accepted_out.abort()
        rejected_out.abort()
        cache.close()
        raise
    finally:
        bar.close()
    rationales_path = accepted_out.commit()
    rejected_path = rejected_out.commit()

    stats = cached.stats.as_dict()
    if critic_cached is not cached:
        stats["critic"] = critic_cached.stats.as_dict()
    elapsed = time.perf_counter() - started
    summary = {**builder.counts.as_dict(), **stats, "seconds": round(elapsed, 3),
               "transitions_per_s": round(builder.counts.transitions / elapsed, 3) if elapsed > 0 else 0.0}
    input_manifest = expert_jsonl.parent / "manifest.json"
    manifest = {
        "schema": SCHEMA,
        "code_version": __version__,
        "teacher": _teacher_record(inner, teacher_config),
        "critic": {"kind": critic_kind, "votes": config.critic_votes,
                   "teacher": critic_cached.describe() if critic_kind in ("llm", "rule+llm") else None},
        "mode": config.mode,
        "config": config.as_dict(),
        "queries": list(QUERIES),
        "query_names": list(QUERY_NAMES),
        "seed_examples": {"count": len(SEED_EXAMPLES), "sha256": seed_examples_sha256()},
        "input": {"path": str(expert_jsonl), "sha256": sha256_file(expert_jsonl),
                  "manifest_sha256": sha256_file(input_manifest) if input_manifest.is_file() else None},
        "outputs": {RATIONALES_FILE: sha256_file(rationales_path), REJECTED_FILE: sha256_file(rejected_path)},
        "summary": summary,
    }
    write_json(out_dir / MANIFEST_FILE, manifest)
    cache.close()
    log.info("D_Rtn: %s", json.dumps(summary, sort_keys=True))
    if summary["transitions"] and not summary["accepted"]:
        log.warning("%s", empty_dataset_message(summary))
    return rationales_path


class EmptyDataset(ValueError):
    """D_Rtn came out empty: nothing to distill (the files stay, rejected.jsonl says why per row)."""


def empty_dataset_message(summary: dict[str, Any]) -> str:
    """Why D_Rtn came out empty, and what to change, from the dominant rejection reason of ``summary``."""
    rejected_by = summary.get("rejected_by") or {}
    cause = max(rejected_by, key=rejected_by.get) if rejected_by else None
    head = f"D_Rtn is empty: all {summary['transitions']} transitions rejected ({rejected_by})"
    if cause == "teacher error":
        return (f"{head}: the teacher failed on every call; check that the endpoint answers and serves the "
                "model (--base-url, --model, --timeout) and see rejected.jsonl for its errors")
    if cause == "invalid input":
        return f"{head}: the input is not a D_exp JSONL from `deder data build` (see rejected.jsonl)"
    # A weak LLM judging itself (SmolLM2 says "No" to everything) leaves nothing to distill.
    return (f"{head}: the critic refused every rationale set; try --critic rule, --mode few-shot, more "
            "--max-retries or a stronger teacher")


def format_summary(summary: dict[str, Any], teacher: str) -> str:
    """The one-paragraph summary the CLI prints."""
    return (
        f"teacher {teacher}: {summary['transitions']} transitions, {summary['accepted']} accepted, "
        f"{summary['rejected']} rejected ({summary['acceptance_rate']:.1%} accepted), {summary['retries']} retries, "
        f"{summary['calls']} teacher calls, {summary['cache_hits']} cache hits, "
        f"{summary['prompt_tokens'] + summary['completion_tokens']} tokens, {summary['seconds']:.1f} s "
        f"({summary['transitions_per_s']:.2f} transitions/s); rejected by {summary['rejected_by']}"
    )
