"""``deder rationales build``: turn an expert dataset D_exp into the rationale dataset D_Rtn."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import yaml

from deder_training.rationales.critic import CRITIC_KINDS
from deder_training.rationales.rationale_config import MODES, RationaleConfig
from deder_training.teachers.teacher_config import TEACHER_KINDS, TeacherConfig

EPILOG = """\
teachers:
  oracle  deterministic annotator from simulator ground truth (not an LLM; the default)
  local   a transformers causal LM in-process: --model DIR or FILE.gguf (default: SmolLM2-135M GGUF)
  openai  any OpenAI-compatible endpoint: --base-url http://host:port/v1 --model NAME; the key comes
          from $DEDER_TEACHER_API_KEY or $OPENAI_API_KEY (or --api-key-env VAR), never the command line

A rerun with the same settings costs no teacher calls (every call is cached in --cache-dir), and an
interrupted run picks up where it stopped. Example:
  deder rationales build --expert runs/default/expert/expert.jsonl --out runs/default/rationales
"""


def _load_yaml(path: str | None) -> dict:
    if not path:
        return {}
    data = yaml.safe_load(Path(path).read_text()) or {}
    if not isinstance(data, dict):
        raise SystemExit(f"--config {path}: expected a mapping with 'teacher' and/or 'rationales' keys")
    return data


def _run_build(args: argparse.Namespace) -> int:
    from deder_training.rationales.build import (
        MANIFEST_FILE,
        EmptyDataset,
        build_rationale_dataset,
        empty_dataset_message,
        format_summary,
    )

    data = _load_yaml(args.config)
    teacher = dict(data.get("teacher") or {})
    rationales = dict(data.get("rationales") or {})
    for key, value in (("kind", args.teacher), ("model", args.model), ("base_url", args.base_url),
                       ("timeout_s", args.timeout), ("concurrency", args.concurrency),
                       ("max_new_tokens", args.max_new_tokens)):
        if value is not None:
            teacher[key] = value
    if args.api_key_env:
        if args.api_key_env not in os.environ:
            raise SystemExit(f"--api-key-env {args.api_key_env}: that environment variable is not set")
        teacher["api_key"] = os.environ[args.api_key_env]
    for key, value in (("mode", args.mode), ("k", args.k), ("max_retries", args.max_retries),
                       ("critic", args.critic), ("critic_votes", args.critic_votes), ("limit", args.limit),
                       ("encoder", args.encoder), ("seed", args.seed), ("wave", args.wave),
                       ("max_consecutive_failures", args.max_consecutive_failures)):
        if value is not None:
            rationales[key] = value
    try:
        teacher_config = TeacherConfig.from_dict(teacher)
        config = RationaleConfig.from_dict(rationales)
    except (TypeError, ValueError) as err:
        raise SystemExit(f"invalid settings: {err}") from err
    path = build_rationale_dataset(args.expert, args.out, teacher_config, config, cache_dir=args.cache_dir,
                                   progress=not args.no_progress)
    manifest = json.loads((path.parent / MANIFEST_FILE).read_text())
    summary = manifest["summary"]
    print(format_summary(summary, manifest["teacher"]["description"]))
    print(f"D_Rtn: {path}")
    if summary["transitions"] and not summary["accepted"]:
        raise EmptyDataset(empty_dataset_message(summary))  # the files stay, for rejected.jsonl's reasons
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``deder rationales`` and its ``build`` subcommand."""
    parser = subparsers.add_parser("rationales", help="build the rationale dataset D_Rtn from D_exp (paper §4.1)",
                                   description="Rationale dataset construction (paper §4.1, Algorithm 2).")
    sub = parser.add_subparsers(dest="rationales_command", metavar="SUBCOMMAND")
    parser.set_defaults(func=lambda _args: parser.print_help() or 2)
    build = sub.add_parser(
        "build", help="ask a teacher the 7 RL-specific queries for every transition, with a self-critic",
        description="Build D_Rtn (rationales.jsonl, rejected.jsonl, manifest.json) from an expert dataset.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    build.add_argument("--expert", required=True, help="D_exp JSONL (one transition per line)")
    build.add_argument("--out", required=True, help="output folder")
    build.add_argument("--config", help="YAML with 'teacher:' (TeacherConfig) and 'rationales:' (RationaleConfig)")
    build.add_argument("--cache-dir", help="teacher call cache folder (default: --out)")
    build.add_argument("--teacher", choices=TEACHER_KINDS, help="teacher kind (default oracle)")
    build.add_argument("--model", help="local: model dir or .gguf file; openai: served model name")
    build.add_argument("--base-url", help="openai: endpoint root, e.g. http://127.0.0.1:8000/v1")
    build.add_argument("--api-key-env", help="openai: name of the environment variable holding the key")
    build.add_argument("--timeout", type=float, help="openai: per-request timeout in seconds")
    build.add_argument("--concurrency", type=int, help="openai: most requests in flight")
    build.add_argument("--max-new-tokens", type=int, help="longest rationale in tokens")
    build.add_argument("--mode", choices=MODES, help="deder (retrieval + critic) or few-shot (ablation)")
    build.add_argument("--k", type=int, help="in-context examples per query")
    build.add_argument("--max-retries", type=int, help="critic rejections retried per transition")
    build.add_argument("--critic", choices=(*CRITIC_KINDS, "auto"), help="critic kind (auto: rule for oracle)")
    build.add_argument("--critic-votes", type=int, help="critic phrasings asked (majority vote)")
    build.add_argument("--encoder", choices=("minilm", "lexical"), help="sentence encoder of the retriever")
    build.add_argument("--wave", type=int, help="transitions annotated at once (with --concurrency)")
    build.add_argument("--limit", type=int, help="only the first N transitions")
    build.add_argument("--seed", type=int, help="seed of retry sampling")
    build.add_argument("--max-consecutive-failures", type=int, metavar="K",
                       help="stop with an error once K transitions in a row fail in the teacher (an unusable "
                            "endpoint; replies received stay cached); 0: never (default 20)")
    build.add_argument("--no-progress", action="store_true", help="no progress bar")
    build.set_defaults(func=_run_build)
