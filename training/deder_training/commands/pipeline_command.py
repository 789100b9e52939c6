"""``deder pipeline``: the main job on the embedded default (no dataset, no network, no GPU)."""

from __future__ import annotations

import argparse
import os
import sys

from deder_training.data.categories import CATEGORIES

DESCRIPTION = """\
Run the whole DeDer pipeline, resumable stage by stage:
  1. expert     PDDL-rule expert rolls out D_exp (default 312 trajectories, procedurally generated
                tasks over the 120 ALFRED scene layouts shipped in the alfworld wheel)
  2. categories the four evaluation categories (Train / Seen / Unseen Spatial / Unseen Environment)
  3. rationales D_Rtn from the teacher (default: the oracle annotator, simulator ground truth)
  4. reasoner   Φ_R (T5 + prompt pools + Ψ) with L_Rtn + L_Con
  5. planner    Φ_P (GPT-2) with L_Plan on Φ_R's own rationales
  6. eval       SR / GC per category, mean ± std over seeds, table + PNG plot
A rerun skips finished stages whose config and inputs are unchanged."""


#: PipelineConfig fields with a flag of their own, by dotted name, generated from the dataclasses
#: (config_cli): the flag, its type, default and help come from the field. Grouped as --help shows them.
GENERAL = ("out", "seed", "data.n_trajectories", "data.tasks", "data.human_per_task", "data.goal_reader", "train_seeds", "eval.limit",
           "max_steps", "eval.constrained", "eval.afford", "eval.rules", "eval.executor", "train.size", "train.reasoner_steps", "train.copy_pretrain_steps",
           "train.planner_steps", "train.reasoner.prompt_length", "train.batch_size", "train.lr",
           "train.lr_schedule", "train.reasoner.ground_task", "train.save_every", "train.device")
TRAINING = ("train.planner_batch_size", "train.warmup_fraction", "train.grad_clip", "train.planner_rationales",
            "train.pretrained_t5", "train.pretrained_gpt2", "train.log_every", "train.progress")
TEACHER = ("teacher.kind", "teacher.model", "teacher.base_url", "teacher.concurrency", "teacher.timeout_s",
           "teacher.max_retries", "teacher.backoff_s", "teacher.max_new_tokens", "teacher.critic_max_new_tokens",
           "teacher.threads", "teacher.device")
RATIONALES = ("rationales.mode", "rationales.k", "rationales.max_retries", "rationales.critic",
              "rationales.critic_votes", "rationales.encoder", "rationales.retry_temperature", "rationales.seed",
              "rationales.limit", "rationales.max_consecutive_failures", "rationales.samples",
              "rationales.temperature", "rationales.decoding", "rationales.contrast_weight",
              "rationales.counterfactual")
KG = ("kg.encoder", "kg.delta", "kg.top_k", "kg.max_triples", "kg.pinned", "kg.level", "kg.reasoner_input",
      "kg.history_steps")
SCALING = ("eval.workers", "train.grad_accum", "train.mixed_precision")
AGGREGATION = ("dagger.rounds", "dagger.beta", "dagger.fresh_tasks", "dagger.reasoner_steps", "dagger.planner_steps",
               "eval.rounds")
GENERATED = (*GENERAL, *TRAINING, *TEACHER, *RATIONALES, *KG, *SCALING, *AGGREGATION)
#: Fields with no flag: set per training stage, or a secret that stays in the environment.
NO_FLAG = {"train.seed": "from --train-seeds", "train.output_dir": "a stage's folder",
           "teacher.api_key": "$DEDER_TEACHER_API_KEY or $OPENAI_API_KEY only, never a command line",
           "rationales.wave": "the openai teacher's concurrency, else 1",
           "rationales.critic_teacher": "a TeacherConfig mapping: `deder rationales build --config`"}
#: Flags not spelled --last-part: a section's prefix, or a name of its own.
PREFIXES = {"teacher": "--teacher-", "rationales": "--rationale-", "kg": "--kg-", "dagger": "--dagger-", "eval": "--eval-"}
FLAGS = {"data.n_trajectories": "--trajectories", "teacher.kind": "--teacher", "eval.constrained": "--constrained",
         "eval.afford": "--afford", "eval.rules": "--rules", "eval.executor": "--executor",
         "train.save_every": "--checkpoint-every"}
CHOICES = {"data.goal_reader": ("finetune", "heads", "off"),
           "teacher.kind": ("oracle", "local", "openai"), "eval.executor": ("agent", "oracle"), "train.size": ("tiny", "paper"),
           "train.lr_schedule": ("constant", "cosine"), "eval.constrained": ("both", "on", "off"),
           "train.mixed_precision": ("no", "bf16", "fp16"), "train.planner_rationales": ("generated", "teacher"),
           "kg.encoder": ("minilm", "lexical"), "kg.level": ("type", "instance"),
           "kg.reasoner_input": ("subgraph", "history"), "rationales.mode": ("deder", "few-shot"),
           "rationales.critic": ("auto", "rule", "llm", "rule+llm", "none"), "rationales.encoder": ("minilm", "lexical"),
           "rationales.decoding": ("teacher", "contrastive")}
#: The category sizes: one flag each for EvalConfig.category_sizes.
SIZE_FLAGS = {category: f"--{category.replace('_', '-')}-size" for category in CATEGORIES}


def flag_of(dest: str) -> str:
    """The flag of a dotted field: FLAGS, else the section's prefix and the field's own name."""
    if dest in FLAGS:
        return FLAGS[dest]
    section, _, name = dest.rpartition(".")
    return PREFIXES.get(section, "--") + name.replace("_", "-")


def register(sub: argparse._SubParsersAction) -> None:
    from deder_training.config_cli import add_config_flags
    from deder_training.pipeline import PRESETS, PipelineConfig

    defaults = PipelineConfig()
    p = sub.add_parser("pipeline", help="run the main job (expert data -> rationales -> Φ_R -> Φ_P -> eval)",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", choices=sorted(PRESETS), default="default",
                   help="named budget: default (about 30 minutes on a 2-core CPU) or long (the default plus "
                        "one on-policy aggregation round over D_exp's tasks and 312 fresh ones, every round "
                        "evaluated; about 75 minutes); flags given explicitly override the preset "
                        "(default: %(default)s)")
    add = lambda group, names, **kw: add_config_flags(  # noqa: E731
        group, PipelineConfig, defaults, names, flags={d: flag_of(d) for d in names}, choices=CHOICES, **kw)
    add(p, GENERAL)
    for category, flag in SIZE_FLAGS.items():
        p.add_argument(flag, type=int, metavar="N", default=defaults.eval.category_sizes[category],
                       help=f"tasks in the {category} evaluation category (default: %(default)s)")
    p.add_argument("--rationale-weight", nargs="+", default=[], metavar="NAME=W",
                   help="weigh single rationales in L_Rtn, e.g. state=0.3 plan_history=0.3 (names: "
                        "goal state plan_history subgoal return_to_go target next_action_type; default: "
                        "all 1, the paper's sum)")
    p.add_argument("--threads", default=defaults.threads,
                   help="torch CPU threads, or auto: the cores not busy when the run starts (default: %(default)s)")
    add(p.add_argument_group("distillation (DistillConfig)"), TRAINING)
    add(p.add_argument_group("teacher (TeacherConfig; its key only from the environment)"), TEACHER)
    add(p.add_argument_group("rationale dataset construction (RationaleConfig)"), RATIONALES)
    add(p.add_argument_group("knowledge graph (KGConfig)"), KG)
    add(p.add_argument_group("scaling out (docs/cluster.md): run under `torchrun --nproc_per_node N -m "
                             "deder_training.cli pipeline ...` or `accelerate launch -m deder_training.cli "
                             "pipeline ...` to train with N data-parallel workers"), SCALING,
        defaults_of={"train.mixed_precision": _launcher_precision()})
    add(p.add_argument_group("on-policy aggregation (DAgger; our extension, not in the paper); "
                             "--preset long sets " + " ".join(f"{flag_of(k)} {v}" for k, v in PRESETS["long"].items())), AGGREGATION,
        defaults_of={name: None for name in PRESETS["long"]})  # unset: the preset decides
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from deder_training.pipeline import PipelineConfig, run_pipeline

    try:
        config = _config(args, PipelineConfig)
    except ValueError as err:
        print(f"deder pipeline: error: {err}{_flag_hint(str(err), PipelineConfig())}", file=sys.stderr)
        return 2
    run_pipeline(config)  # bad data paths or contents end in deder's one error line (cli.main)
    return 0


def _flag_hint(message: str, defaults) -> str:
    """`` (--flag)`` when ``message`` names a field (``DistillConfig.save_every``) that a flag sets."""
    from deder_training.config_cli import dotted_get

    for dest in GENERATED:
        parent, _, name = dest.rpartition(".")
        owner = type(dotted_get(defaults, parent)).__name__ if parent else "PipelineConfig"
        if f"{owner}.{name} " in message:
            return f" ({flag_of(dest)})"
    return ""


def _launcher_precision() -> str:
    """``accelerate launch --mixed_precision X`` exports ACCELERATE_MIXED_PRECISION=X; else no."""
    value = os.environ.get("ACCELERATE_MIXED_PRECISION", "no").lower()
    return value if value in ("no", "bf16", "fp16") else "no"


def _weights(pairs: list[str]) -> tuple[float, ...] | None:
    """``["state=0.3", ...]`` -> ReasonerConfig.rationale_weights in QUERIES order (None: none given, the
    paper's unweighted sum); a malformed pair or an unknown name is a ValueError naming it."""
    from deder_msgs_py.prompts import QUERY_NAMES

    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        try:
            out[name] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name:
            raise ValueError(f"--rationale-weight expects NAME=W pairs, got {pair!r}")
    unknown = sorted(set(out) - set(QUERY_NAMES))
    if unknown:
        raise ValueError(f"--rationale-weight: unknown rationales {unknown}; known: {list(QUERY_NAMES)}")
    return tuple(out.get(name, 1.0) for name in QUERY_NAMES) if out else None


def _config(args: argparse.Namespace, PipelineConfig):  # noqa: N803 - the class, imported lazily
    from deder_training.config_cli import dotted_get, values_from_args, with_values
    from deder_training.pipeline import PRESETS

    defaults = PipelineConfig()
    fallback = {**{name: dotted_get(defaults, name) for name in GENERATED},
                **PRESETS[args.preset]}  # an explicit flag, else the preset's value, else the default
    values = values_from_args(args, GENERATED, fallback)
    values["eval.category_sizes"] = {category: getattr(args, flag[2:].replace("-", "_"))
                                     for category, flag in SIZE_FLAGS.items()}
    values["train.reasoner.rationale_weights"] = _weights(args.rationale_weight)
    values["threads"] = int(args.threads) if str(args.threads).isdigit() else args.threads
    return with_values(defaults, values)
