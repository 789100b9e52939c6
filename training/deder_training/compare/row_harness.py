"""``deder compare``'s harness: every row on the same data, tasks, evaluation and seeds, resumable per row.

Each row lives in ``<out>/rows/<name>/`` and is finished when its ``row.json`` holds the hash of the
config that made it: a rerun never recomputes a finished row, and a changed config recomputes only the
rows it touches (a trained row resumes through the pipeline's own stages). Trained rows whose data config
equals the first trained row's link its data stages (D_exp, the categories, D_Rtn, the KG) instead of
building them again.
"""

from __future__ import annotations

import functools
import json
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from deder_msgs_py.serving import serving_line

from deder_training.compare.methods import Method, check_teacher
from deder_training.compare.row_games import GamesSettings, play_games, write_row
from deder_training.config_cli import with_values
from deder_training.pipeline import PipelineConfig, build_stages, run_pipeline
from deder_training.stages import config_hash

DATA_STAGES = ("expert", "categories", "rationales", "kg")
ROW_FILE = "row.json"


def row_config(method: Method, base: PipelineConfig, out: Path) -> PipelineConfig:
    """The PipelineConfig of a trained row: the base with the row's overrides, under its own folder."""
    return with_values(base, {**method.overrides, "out": str(out / "rows" / method.name)})


def _data_configs(config: PipelineConfig) -> list[dict]:
    return [stage.config for stage, _ in build_stages(config) if stage.name in DATA_STAGES]


def share_data(config: PipelineConfig, owner: PipelineConfig) -> bool:
    """Link ``owner``'s data stages into ``config``'s run folder when both build the same data; returns
    whether they are shared."""
    if _data_configs(config) != _data_configs(owner):
        return False
    root, source = Path(config.out), Path(owner.out)
    root.mkdir(parents=True, exist_ok=True)
    for name in DATA_STAGES:
        link = root / name
        if not link.exists() and not link.is_symlink():
            link.symlink_to((source / name).resolve(), target_is_directory=True)
    return True


def _read_row(path: Path, key: str) -> dict | None:
    try:
        row = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return row if isinstance(row, dict) and row.get("config_sha256") == key else None


def _results_of(eval_dir: Path) -> dict:
    return json.loads((eval_dir / "results.json").read_text())


def _policy_parts(config: PipelineConfig) -> dict[int, tuple[Path, Path]]:
    from deder_training.evaluation.policy_dir import policy_parts

    return {s: tuple(policy_parts(Path(config.out) / f"seed{s}", config.dagger.rounds)) for s in config.train_seeds}


class _Timed:
    """A policy whose act() calls are timed (wall clock, seconds, into ``times``)."""

    def __init__(self, policy: Any, times: list[float]) -> None:
        self.policy, self.times = policy, times

    def reset(self, task_description: str) -> None:
        self.policy.reset(task_description)

    def act(self, observation: str) -> str:
        start = time.perf_counter()
        try:
            return self.policy.act(observation)
        finally:
            self.times.append(time.perf_counter() - start)


def inference_ms(factory: Callable, categories_dir: Path, max_steps: int, n_tasks: int) -> dict[str, float]:
    """Median and mean wall time of one act() (for DeDer U, V, Φ_R, Φ_P; one episode at a time, a batch of
    one) over the episodes of ``n_tasks`` tasks spread over the Seen category, in ms."""
    from deder_training.data.categories import load_categories
    from deder_training.evaluation.harness import spread_subset
    from deder_training.sim.lockstep import run_lockstep

    times: list[float] = []
    for task in spread_subset(load_categories(categories_dir)["seen"], n_tasks):
        run_lockstep([(_Timed(factory(task, 0), times), task)], max_steps)
    if not times:
        return {"median": 0.0, "mean": 0.0, "steps": 0}
    return {"median": 1000 * statistics.median(times), "mean": 1000 * statistics.fmean(times), "steps": len(times)}


def row_serving(config: PipelineConfig, method: Method):
    """What a row's policy is served with: its config's serving, with a run-time row's ``serving`` keys."""
    return config.serving().overridden(method.serving, f"row {method.name}")[0]


def _deder_factory(checkpoints: dict[int, tuple[Path, Path]], config: PipelineConfig, method: Method) -> Callable:
    from deder_training.evaluation.harness import checkpoints_factory

    return checkpoints_factory(dict(list(checkpoints.items())[:1]), config.kg, view=method.view,
                               **row_serving(config, method).factory_kwargs())


def _builtin_row(method: Method, config: PipelineConfig, row_dir: Path) -> tuple[dict, Callable]:
    """A registered no-model policy (rules-only, the expert) on the first trained row's tasks and seeds."""
    from deder_training.data.categories import load_categories
    from deder_training.evaluation.harness import evaluate_categories, make_policy_factory, spread_subset

    serving = row_serving(config, method)
    factory = make_policy_factory(method.builtin, serving.rules())
    categories = {name: spread_subset(tasks, config.eval.limit)
                  for name, tasks in load_categories(Path(config.out) / "categories").items()}
    report = evaluate_categories(factory, categories, row_dir / "eval", seeds=list(config.train_seeds),
                                 max_steps=config.max_steps, executor=serving.executor,
                                 config={"policy": method.builtin, "serving": serving.to_dict(),
                                         "limit_per_category": config.eval.limit})
    return report, factory


def lm_factory(planner: str, lm: Any, config: PipelineConfig, serving=None) -> Callable:
    """The policy factory of language planner ``planner`` over ``lm``: SayCan on the KG alone (with
    ``serving``, over the plans its rules leave), ZSP and LLM-Planner with in-context examples from the
    expert's episodes in the run folder's D_exp."""
    from deder_training.compare.saycan import SayCanFactory

    if planner == "saycan":
        return SayCanFactory(lm, config.kg, serving)
    from deder_training.compare.incontext import BankedFactory, ExampleBank
    from deder_training.compare.llm_planner import LLMPlannerPolicy
    from deder_training.compare.zsp import ZSPPolicy

    policies = {"zsp": ZSPPolicy, "llm-planner": LLMPlannerPolicy}
    if planner not in policies:
        raise ValueError(f"unknown language planner {planner!r}; expected saycan or one of {sorted(policies)}")
    bank = ExampleBank.from_jsonl(Path(config.out) / "expert" / "expert.jsonl")
    return BankedFactory(policies[planner], lm, bank, config.kg)


def require_scores(method: Method, model: Any) -> None:
    """Check, before a row that scores plans plays, that its LM gives log-probabilities (while playing, a
    failed call would only count as a policy error of that step).

    Raises:
        openai_lm.LMError: naming the row and what the endpoint lacks.
    """
    from deder_training.compare.openai_lm import SCORING_ROWS, LMError

    if method.lm_planner in SCORING_ROWS:
        try:
            model.score("Task:", ["End"])
        except LMError as err:
            raise LMError(f"row {method.name!r} needs log-probabilities from its LM: {err}") from err


def _lm_serving(config: PipelineConfig, method: Method):
    """A language-planner row's rules: its ``serving`` keys over the config's serving, or None (the planner's own)."""
    return row_serving(config, method) if method.serving else None


def _lm_row(method: Method, config: PipelineConfig, row_dir: Path, lm: LMSettings) -> tuple[dict, Callable, str]:
    """A language planner's results on the first trained row's tasks (``lm.limit`` per category)."""
    from deder_training.data.categories import load_categories
    from deder_training.evaluation.harness import evaluate_categories, spread_subset

    model = lm.load()
    require_scores(method, model)
    factory = lm_factory(method.lm_planner, model, config, _lm_serving(config, method))
    categories = {name: spread_subset(tasks, lm.limit)
                  for name, tasks in load_categories(Path(config.out) / "categories").items()}
    report = evaluate_categories(factory, categories, row_dir / "eval", seeds=list(config.train_seeds),
                                 max_steps=config.max_steps, config={"policy": method.lm_planner, "lm": model.name,
                                                                     "limit_per_category": lm.limit},
                                 executor=config.eval.executor)
    return report, factory, model.name


@dataclass(frozen=True)
class LMSettings:
    """The LM of the language-planner rows: ``model`` (a model directory or ``.gguf``, "" = SmolLM2, or
    ``openai:URL[#MODEL]`` for an OpenAI-compatible endpoint) and the tasks per category they play (an LM
    on a CPU is slow)."""

    model: str = ""
    limit: int = 10
    threads: int = 1

    def load(self) -> Any:
        """The LM, ``lm.LocalLM`` or ``openai_lm.OpenAILM``: loaded once per process, shared by the rows."""
        return _load_lm(self.model, self.threads)


@functools.cache
def _load_lm(model: str, threads: int) -> Any:
    from deder_training.compare.openai_lm import load_lm

    return load_lm(model, threads=threads)


def run_rows(methods: Sequence[Method], base: PipelineConfig, out: Path, timing_tasks: int = 3,
             log: Callable[[str], None] = print, lm: LMSettings = LMSettings(),
             games: GamesSettings | None = None) -> dict[str, dict]:
    """Run (or resume) every row; returns ``{name: row}`` with each row's results and config hash, and with
    ``games``' splits its results on those ALFWorld games (compare/row_games.py)."""
    from deder_training.evaluation.harness import evaluate_checkpoints

    check_teacher(list(methods), base.teacher.kind)
    rows: dict[str, dict] = {}
    configs: dict[str, PipelineConfig] = {}
    owner: PipelineConfig | None = None
    for method in methods:
        row_dir = out / "rows" / method.name
        if method.trains:
            config = row_config(method, base, out)
            ref_key = None
        elif method.lm_planner is not None or method.builtin is not None:
            if owner is None:
                raise ValueError(f"row {method.name!r} plays the first trained row's tasks: run the row 'deder' as well")
            config = owner
            ref_key = {"data_sha256": rows[Path(owner.out).name]["data_sha256"],
                       **({"lm": asdict(lm)} if method.lm_planner is not None else {})}
        else:
            if method.policy_of not in configs:
                raise ValueError(f"row {method.name!r} plays {method.policy_of!r}'s policy: run that row too")
            config, ref_key = configs[method.policy_of], rows[method.policy_of]["config_sha256"]
        plain = {k: v for k, v in config.to_dict().items() if k != "out"}
        if not config.rationales.changed():  # the section came later: the rows of before keep their hash
            plain.pop("rationales")
        # The number of evaluation processes changes no result: the key holds the default, so that a rerun
        # with --set eval.workers=N resumes the rows finished with one.
        hashed = {**plain, "eval": {**plain["eval"], "workers": 1}}
        key = config_hash({"method": method.name, "overrides": method.overrides, "config": hashed,
                           "view": method.view.name, "policy_of": ref_key, "timing_tasks": timing_tasks,
                           **({"serving": method.serving} if method.serving else {})})
        configs[method.name] = config
        done = _read_row(row_dir / ROW_FILE, key)
        if done is not None:
            log(f"[compare] {method.name}: finished already, skipping ({row_dir})")
            rows[method.name] = done
            owner = owner or (config if method.trains else None)
            _games(method, config, done, row_dir, games, lm, log)
            continue
        log(f"[compare] {method.name}: running -> {row_dir}")
        if method.lm_planner is None:  # the row's policy is scored (and exported) with its config's serving
            log(serving_line(f"[compare] {method.name}", row_dir, row_serving(config, method), method.serving))
        lm_name = None
        if method.lm_planner is not None:
            results, factory, lm_name = _lm_row(method, config, row_dir, lm)
        elif method.builtin is not None:
            results, factory = _builtin_row(method, config, row_dir)
        elif method.trains:
            shared = owner is not None and share_data(config, owner)
            if shared:
                log(f"[compare] {method.name}: data stages shared with {owner.out}")
            owner = owner or config
            eval_dir = run_pipeline(config, log=log)
            results = _results_of(eval_dir / ("constrained" if config.eval.constrained != "off" else ""))
            factory = _deder_factory(_policy_parts(config), config, method)
        else:
            checkpoints = _policy_parts(config)
            factory = _deder_factory(checkpoints, config, method)
            results = evaluate_checkpoints(checkpoints, Path(config.out) / "categories", row_dir / "eval",
                                           row_serving(config, method), kg_config=config.kg, limit=config.eval.limit,
                                           workers=config.eval.workers, view=method.view)
        row: dict[str, Any] = {"method": method.name, "label": method.label, "tables": list(method.tables),
                               "config_sha256": key, "overrides": method.overrides, "view": method.view.name,
                               "policy_of": method.policy_of, "config": plain, "seeds": list(config.train_seeds),
                               "data_sha256": results.get("data_sha256", {}), "results": results["results"],
                               "lm": lm_name, "limit_per_category": lm.limit if lm_name else config.eval.limit,
                               "inference_ms": inference_ms(factory, Path(config.out) / "categories",
                                                            config.max_steps, timing_tasks)}
        write_row(row, row_dir / ROW_FILE)
        rows[method.name] = row
        _games(method, config, row, row_dir, games, lm, log)
    return rows


def _games(method: Method, config: PipelineConfig, row: dict, row_dir: Path, games: GamesSettings | None,
           lm: LMSettings, log: Callable[[str], None]) -> None:
    """The row's policy on the ALFWorld games of ``games`` it has not played yet (``row.json`` rewritten)."""
    if games is None or not games.splits:
        return
    if method.lm_planner is not None:  # in this process (the LM is loaded once), on --lm-limit games per split
        builder, workers, limit = (lambda: lm_factory(method.lm_planner, lm.load(), config,
                                                      _lm_serving(config, method))), 1, lm.limit
    elif method.builtin is not None:
        from deder_training.evaluation.harness import make_policy_factory

        builder = functools.partial(make_policy_factory, method.builtin, row_serving(config, method).rules())
        workers, limit = config.eval.workers, 0
    else:
        from deder_training.evaluation.harness import checkpoints_factory

        builder = functools.partial(checkpoints_factory, _policy_parts(config), config.kg, view=method.view,
                                    **row_serving(config, method).factory_kwargs())
        workers, limit = config.eval.workers, 0
    if play_games(row, row_dir, builder, games, workers=workers, limit=limit, log=log):
        write_row(row, row_dir / ROW_FILE)
