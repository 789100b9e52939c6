"""``deder rationales build``: turn an expert dataset D_exp into the rationale dataset D_Rtn."""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from deder_training.config_cli import add_config_flags, add_options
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
    for dest in SETTINGS:  # a flag given wins over --config's YAML
        section, _, key = dest.partition(".")
        if getattr(args, dest) is not None:
            (teacher if section == "teacher" else rationales)[key] = getattr(args, dest)
    if args.api_key_env:
        if args.api_key_env not in os.environ:
            raise SystemExit(f"--api-key-env {args.api_key_env}: that environment variable is not set")
        teacher["api_key"] = os.environ[args.api_key_env]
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


@dataclass(frozen=True)
class RationalesOptions:
    """``deder rationales build``'s own options; the teacher's and the construction's flags are generated
    from TeacherConfig and RationaleConfig (SETTINGS), unset unless given: --config's YAML, then the
    dataclass default decide."""

    expert: str = ""
    """D_exp JSONL (one transition per line)"""
    out: str = ""
    """output folder"""
    config: str | None = None
    """YAML with 'teacher:' (TeacherConfig) and 'rationales:' (RationaleConfig)"""
    cache_dir: str | None = None
    """teacher call cache folder"""
    api_key_env: str | None = None
    """openai: name of the environment variable holding the key"""
    no_progress: bool = False
    """no progress bar"""


@dataclass(frozen=True)
class Settings:
    """What --config's YAML holds: the teacher and the construction, reached by dotted flags."""

    teacher: TeacherConfig = field(default_factory=TeacherConfig)
    rationales: RationaleConfig = field(default_factory=RationaleConfig)


#: The TeacherConfig and RationaleConfig fields with a flag, by dotted name.
SETTINGS = ("teacher.kind", "teacher.model", "teacher.base_url", "teacher.timeout_s", "teacher.concurrency",
            "teacher.max_new_tokens", "rationales.mode", "rationales.k", "rationales.max_retries",
            "rationales.critic", "rationales.critic_votes", "rationales.encoder", "rationales.wave",
            "rationales.limit", "rationales.seed", "rationales.max_consecutive_failures")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``deder rationales`` and its ``build`` subcommand (hand-written sub-subcommand)."""
    parser = subparsers.add_parser("rationales", help="build the rationale dataset D_Rtn from D_exp (paper §4.1)",
                                   description="Rationale dataset construction (paper §4.1, Algorithm 2).")
    sub = parser.add_subparsers(dest="rationales_command", metavar="SUBCOMMAND")
    parser.set_defaults(func=lambda _args: parser.print_help() or 2)
    build = sub.add_parser(
        "build", help="ask a teacher the 7 RL-specific queries for every transition, with a self-critic",
        description="Build D_Rtn (rationales.jsonl, rejected.jsonl, manifest.json) from an expert dataset.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_options(build, RationalesOptions, ("expert", "out", "config", "cache_dir"),
                shown={"expert": "", "out": "", "config": "", "cache_dir": "--out"},
                options={"expert": {"required": True}, "out": {"required": True}})
    add_config_flags(build, Settings, Settings(), SETTINGS, defaults_of=dict.fromkeys(SETTINGS),
                     flags={"teacher.kind": "--teacher", "teacher.timeout_s": "--timeout"},
                     choices={"teacher.kind": TEACHER_KINDS, "rationales.mode": MODES,
                              "rationales.critic": (*CRITIC_KINDS, "auto"),
                              "rationales.encoder": ("minilm", "lexical")},
                     shown={"rationales.limit": "all"}, options={"rationales.max_consecutive_failures": {"metavar": "K"}})
    add_options(build, RationalesOptions, ("api_key_env", "no_progress"), shown=dict.fromkeys(("api_key_env", "no_progress"), ""),
                options={"no_progress": {"action": "store_true"}})
    build.set_defaults(func=_run_build)
