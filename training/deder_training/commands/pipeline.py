"""``deder pipeline``: the main job on the embedded default (no dataset, no network, no GPU)."""

from __future__ import annotations

import argparse
import os
import sys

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


#: PipelineConfig fields with a flag of their own, generated from the dataclass (config_cli): the flag,
#: its type, default and help come from the field. Grouped as --help shows them.
GENERAL = ("out", "seed", "n_trajectories", "tasks", "human_per_task", "train_seeds", "eval_limit", "max_steps",
           "teacher", "teacher_model", "teacher_base_url", "teacher_concurrency", "size", "reasoner_steps",
           "copy_pretrain_steps", "planner_steps", "prompt_length", "batch_size", "lr", "lr_schedule",
           "ground_task", "constrained", "checkpoint_every", "device")
SCALING = ("eval_workers", "grad_accum", "mixed_precision")
AGGREGATION = ("dagger_rounds", "dagger_beta", "dagger_fresh_tasks", "dagger_reasoner_steps",
               "dagger_planner_steps", "eval_rounds")
#: Flags not spelled --field-name, and the choices of string fields.
FLAGS = {"n_trajectories": "--trajectories"}
CHOICES = {"teacher": ("oracle", "local", "openai"), "size": ("tiny", "paper"), "lr_schedule": ("constant", "cosine"),
           "constrained": ("both", "on", "off"), "mixed_precision": ("no", "bf16", "fp16")}
#: The category sizes: one flag each for PipelineConfig.category_sizes.
SIZE_FLAGS = {"train": "--train-size", "seen": "--seen-size", "unseen_spatial": "--unseen-spatial-size",
              "unseen_environment": "--unseen-environment-size"}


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
    add_config_flags(p, PipelineConfig, defaults, GENERAL, flags=FLAGS, choices=CHOICES)
    for category, flag in SIZE_FLAGS.items():
        p.add_argument(flag, type=int, metavar="N", default=defaults.category_sizes[category],
                       help=f"tasks in the {category} evaluation category (default: %(default)s)")
    p.add_argument("--kg-encoder", choices=["minilm", "lexical"], default=defaults.kg["encoder"],
                   help="relevance function S of the KG retriever (default: %(default)s)")
    p.add_argument("--rationale-weight", nargs="+", default=[], metavar="NAME=W",
                   help="weigh single rationales in L_Rtn, e.g. state=0.3 plan_history=0.3 (names: "
                        "goal state plan_history subgoal return_to_go target next_action_type; default: "
                        "all 1, the paper's sum)")
    p.add_argument("--threads", default=defaults.threads,
                   help="torch CPU threads, or auto: the cores not busy when the run starts (default: %(default)s)")
    g = p.add_argument_group("scaling out (docs/cluster.md): run under `torchrun --nproc_per_node N -m "
                             "deder_training.cli pipeline ...` or `accelerate launch -m deder_training.cli "
                             "pipeline ...` to train with N data-parallel workers")
    add_config_flags(g, PipelineConfig, defaults, SCALING, choices=CHOICES,
                     defaults_of={"mixed_precision": _launcher_precision()})
    g = p.add_argument_group("on-policy aggregation (DAgger; our extension, not in the paper); "
                             f"--preset long sets {PRESETS['long']}")
    add_config_flags(g, PipelineConfig, defaults, AGGREGATION, choices=CHOICES,
                     defaults_of={name: None for name in PRESETS["long"]})  # unset: the preset decides
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from deder_training.pipeline import PipelineConfig, run_pipeline

    try:
        config = _config(args, PipelineConfig)
    except ValueError as err:
        print(f"deder pipeline: error: {err}", file=sys.stderr)
        return 2
    run_pipeline(config)  # bad data paths or contents end in deder's one error line (cli.main)
    return 0


def _launcher_precision() -> str:
    """``accelerate launch --mixed_precision X`` exports ACCELERATE_MIXED_PRECISION=X; else no."""
    value = os.environ.get("ACCELERATE_MIXED_PRECISION", "no").lower()
    return value if value in ("no", "bf16", "fp16") else "no"


def _weights(pairs: list[str]) -> dict[str, float]:
    """``["state=0.3", ...]`` -> ``{"state": 0.3}``; a malformed pair is a ValueError naming it."""
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        try:
            out[name] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name:
            raise ValueError(f"--rationale-weight expects NAME=W pairs, got {pair!r}")
    return out


def _config(args: argparse.Namespace, PipelineConfig):  # noqa: N803 - the class, imported lazily
    from deder_training.config_cli import values_from_args
    from deder_training.pipeline import PRESETS

    defaults = PipelineConfig()
    fallback = {**{name: getattr(defaults, name) for name in (*GENERAL, *SCALING, *AGGREGATION)},
                **PRESETS[args.preset]}  # an explicit flag, else the preset's value, else the default
    return PipelineConfig(
        **values_from_args(args, (*GENERAL, *SCALING, *AGGREGATION), fallback),
        category_sizes={category: getattr(args, flag[2:].replace("-", "_")) for category, flag in SIZE_FLAGS.items()},
        kg={"encoder": args.kg_encoder}, threads=int(args.threads) if str(args.threads).isdigit() else args.threads,
        rationale_weights=_weights(args.rationale_weight),
    )
