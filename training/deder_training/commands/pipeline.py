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


def register(sub: argparse._SubParsersAction) -> None:
    from deder_training.pipeline import PRESETS, PipelineConfig

    defaults = PipelineConfig()
    p = sub.add_parser("pipeline", help="run the main job (expert data -> rationales -> Φ_R -> Φ_P -> eval)",
                       description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default=defaults.out, help="output root (default: %(default)s)")
    p.add_argument("--preset", choices=sorted(PRESETS), default="default",
                   help="named budget: default (about 30 minutes on a 2-core CPU) or long (the default plus "
                        "one on-policy aggregation round over D_exp's tasks and 312 fresh ones, every round "
                        "evaluated; about 75 minutes); flags given explicitly override the preset "
                        "(default: %(default)s)")
    p.add_argument("--seed", type=int, default=defaults.seed, help="data and training seed (default: %(default)s)")
    p.add_argument("--trajectories", type=int, default=defaults.n_trajectories, help="expert trajectories (default: %(default)s)")
    p.add_argument("--train-size", type=int, default=defaults.category_sizes["train"], help="Train category size (default: %(default)s)")
    p.add_argument("--seen-size", type=int, default=defaults.category_sizes["seen"], help="Seen category size (default: %(default)s)")
    p.add_argument("--unseen-spatial-size", type=int, default=defaults.category_sizes["unseen_spatial"],
                   help="Unseen Spatial category size (default: %(default)s)")
    p.add_argument("--unseen-environment-size", type=int, default=defaults.category_sizes["unseen_environment"],
                   help="Unseen Environment category size (default: %(default)s)")
    p.add_argument("--train-seeds", type=int, nargs="+", default=list(defaults.train_seeds),
                   help="train one (Φ_R, Φ_P) pair per seed; SR/GC are mean ± std over them "
                        "(paper: 0 1 2; default: %(default)s)")
    p.add_argument("--eval-limit", type=int, default=defaults.eval_limit,
                   help="at most this many tasks per category are evaluated, spread evenly; 0 = all "
                        "(default: %(default)s)")
    p.add_argument("--max-steps", type=int, default=defaults.max_steps, help="step limit per episode (default: %(default)s)")
    p.add_argument("--teacher", choices=["oracle", "local", "openai"], default=defaults.teacher,
                   help="rationale teacher (default: %(default)s; oracle = simulator ground truth)")
    p.add_argument("--teacher-model", default=defaults.teacher_model,
                   help="openai: the served model name (default: $DEDER_TEACHER_MODEL or $OPENAI_MODEL); "
                        "local: a model folder or .gguf file (default: the SmolLM2 GGUF)")
    p.add_argument("--teacher-base-url", default=defaults.teacher_base_url,
                   help="openai: endpoint root, e.g. http://127.0.0.1:8000/v1 (default: $DEDER_TEACHER_BASE_URL "
                        "or $OPENAI_BASE_URL); the key comes from $DEDER_TEACHER_API_KEY or $OPENAI_API_KEY")
    p.add_argument("--teacher-concurrency", type=int, default=defaults.teacher_concurrency,
                   help="openai: requests in flight (default: %(default)s)")
    p.add_argument("--size", choices=["tiny", "paper"], default=defaults.size, help="model sizes (default: %(default)s)")
    p.add_argument("--reasoner-steps", type=int, default=defaults.reasoner_steps, help="Φ_R optimizer steps (default: %(default)s)")
    p.add_argument("--copy-pretrain-steps", type=int, default=defaults.copy_pretrain_steps,
                   help="copy pretraining of a from-scratch T5 before Φ_R (0: none; default: %(default)s)")
    p.add_argument("--planner-steps", type=int, default=defaults.planner_steps, help="Φ_P optimizer steps (default: %(default)s)")
    p.add_argument("--kg-encoder", choices=["minilm", "lexical"], default=defaults.kg["encoder"],
                   help="relevance function S of the KG retriever (default: %(default)s)")
    p.add_argument("--prompt-length", type=int, default=defaults.prompt_length,
                   help="soft prompt length per pool (paper: 20; tiny default: %(default)s)")
    p.add_argument("--batch-size", type=int, default=defaults.batch_size,
                   help="Φ_R anchors per optimizer step (default: %(default)s)")
    p.add_argument("--lr", type=float, default=defaults.lr, help="peak learning rate of both loops (default: %(default)s)")
    p.add_argument("--rationale-weight", nargs="+", default=[], metavar="NAME=W",
                   help="weigh single rationales in L_Rtn, e.g. state=0.3 plan_history=0.3 (names: "
                        "goal state plan_history subgoal return_to_go target next_action_type; default: "
                        "all 1, the paper's sum)")
    p.add_argument("--ground-task", action=argparse.BooleanOptionalAction, default=defaults.ground_task,
                   help="follow the task in Φ_R's input by the KG types its words name, e.g. 'put the keys on "
                        "the couch objects: KeyChain Sofa' (our extension; default: %(default)s)")
    p.add_argument("--lr-schedule", choices=["constant", "cosine"], default=defaults.lr_schedule,
                   help="learning-rate schedule after a 5%% linear warm-up (default: %(default)s)")
    p.add_argument("--constrained", choices=["both", "on", "off"], default=defaults.constrained,
                   help="evaluate Φ_P with decoding constrained to the plan grammar and the KG's objects, "
                        "without, or both (default: %(default)s)")
    p.add_argument("--threads", default=defaults.threads,
                   help="torch CPU threads, or auto: the cores not busy when the run starts (default: %(default)s)")
    p.add_argument("--checkpoint-every", type=int, default=defaults.checkpoint_every,
                   help="training checkpoint every N optimizer steps, what a killed run loses at most "
                        "(default: %(default)s)")
    p.add_argument("--device", default=defaults.device,
                   help="torch device of the training loops: cpu or cuda[:N] (default: %(default)s)")
    g = p.add_argument_group("scaling out (docs/cluster.md): run under `torchrun --nproc_per_node N -m "
                             "deder_training.cli pipeline ...` or `accelerate launch -m deder_training.cli "
                             "pipeline ...` to train with N data-parallel workers")
    g.add_argument("--eval-workers", type=int, default=defaults.eval_workers,
                   help="processes playing the evaluation's episodes, with the results of one (default: %(default)s)")
    g.add_argument("--grad-accum", type=int, default=defaults.grad_accum,
                   help="gradient accumulation: parts each worker cuts its share of a batch into, one backward "
                        "each (the same update with less memory; default: %(default)s)")
    g.add_argument("--mixed-precision", choices=["no", "bf16", "fp16"], default=_launcher_precision(),
                   help="autocast of the training loops; fp16 needs --device cuda (default: accelerate launch's "
                        "--mixed_precision, else no)")
    p.add_argument("--tasks", default=defaults.tasks, metavar="procgen|alfred:DIR",
                   help="task source of D_exp: procgen (default, no dataset) or alfred:DIR, real ALFRED trials "
                        "(json_2.1.0 layout, e.g. ../shared/data/alfred/json_2.1.0/train) with their human "
                        "descriptions; --trajectories then counts trials")
    p.add_argument("--human-per-task", type=int, default=defaults.human_per_task,
                   help="alfred: episodes per trial with a human annotation as the task text (default: %(default)s)")
    g = p.add_argument_group("on-policy aggregation (DAgger; our extension, not in the paper)")
    g.add_argument("--dagger-rounds", type=int, default=None,
                   help="rounds of rolling the student out, labelling its states with the expert and the teacher, "
                        f"and training on; 0 = the paper's offline distillation (default: {defaults.dagger_rounds}, "
                        f"--preset long: {PRESETS['long']['dagger_rounds']})")
    g.add_argument("--dagger-beta", type=float, default=defaults.dagger_beta,
                   help="round r executes the expert's plan with probability beta^r (default: %(default)s)")
    g.add_argument("--dagger-fresh-tasks", type=int, default=None,
                   help=f"new procedural tasks per round beside D_exp's own (default: {defaults.dagger_fresh_tasks}, "
                        f"--preset long: {PRESETS['long']['dagger_fresh_tasks']})")
    g.add_argument("--dagger-reasoner-steps", type=int, default=defaults.dagger_reasoner_steps,
                   help="Φ_R steps per round (default: %(default)s)")
    g.add_argument("--dagger-planner-steps", type=int, default=defaults.dagger_planner_steps,
                   help="Φ_P steps per round (default: %(default)s)")
    g.add_argument("--eval-rounds", action="store_true", default=None,
                   help="also evaluate every earlier round's policy (constrained), under eval/rounds/ "
                        "(on with --preset long)")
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
    from deder_training.pipeline import PRESETS

    defaults, preset = PipelineConfig(), PRESETS[args.preset]

    def pick(name: str):  # an explicit flag, else the preset's value, else PipelineConfig's default
        given = getattr(args, name)
        return given if given is not None else preset.get(name, getattr(defaults, name))

    return PipelineConfig(
        out=args.out, seed=args.seed, n_trajectories=args.trajectories,
        category_sizes={"train": args.train_size, "seen": args.seen_size,
                        "unseen_spatial": args.unseen_spatial_size,
                        "unseen_environment": args.unseen_environment_size},
        train_seeds=tuple(args.train_seeds), eval_limit=args.eval_limit,
        max_steps=args.max_steps, teacher=args.teacher, size=args.size, teacher_model=args.teacher_model,
        teacher_base_url=args.teacher_base_url, teacher_concurrency=args.teacher_concurrency,
        reasoner_steps=args.reasoner_steps, planner_steps=args.planner_steps,
        copy_pretrain_steps=args.copy_pretrain_steps,
        kg={"encoder": args.kg_encoder}, threads=int(args.threads) if str(args.threads).isdigit() else args.threads,
        prompt_length=args.prompt_length, batch_size=args.batch_size,
        lr=args.lr, lr_schedule=args.lr_schedule, constrained=args.constrained,
        rationale_weights=_weights(args.rationale_weight), ground_task=args.ground_task,
        tasks=args.tasks, human_per_task=args.human_per_task, dagger_rounds=pick("dagger_rounds"),
        dagger_beta=args.dagger_beta, dagger_fresh_tasks=pick("dagger_fresh_tasks"),
        dagger_reasoner_steps=args.dagger_reasoner_steps, dagger_planner_steps=args.dagger_planner_steps,
        eval_rounds=pick("eval_rounds"), device=args.device, checkpoint_every=args.checkpoint_every,
        grad_accum=args.grad_accum, mixed_precision=args.mixed_precision, eval_workers=args.eval_workers,
    )
