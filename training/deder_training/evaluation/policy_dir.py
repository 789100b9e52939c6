"""The policy directory: the one place that resolves, loads and writes a trained DederPolicy on disk, for
``deder up``, ``deder eval`` / ``deder games``, ``deder bag``, the pipeline's export and the tests.

A **DederPolicy directory** holds::

    kg_config.json   the KGConfig the policy was trained with (deder_kg_node.graph.KG_CONFIG_FILE)
    reasoner/        Φ_R's save_pretrained checkpoint (deder_pretrained.policy)
    planner/         Φ_P's save_pretrained checkpoint

``resolve`` also accepts, for convenience, what a run leaves behind: a ``deder pipeline`` output folder
(its first training seed's exported ``seed<N>/policy``), one seed of a run (``reasoner/final`` and
``planner/final``, the KG config read from the reasoner stage's ``stage.json``), and bare ``reasoner/`` +
``planner/`` checkpoints without a KG config (KGConfig defaults). On the robot, kg_node reads the same
``kg_config.json`` with the same ``KGConfig.from_json_file`` (deder_kg_node.node_config).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deder_kg_node.graph import KG_CONFIG_FILE, KGConfig

PARTS = ("reasoner", "planner")


@dataclass(frozen=True)
class PolicyDir:
    """Where one trained policy's parts are: its KG config and the Φ_R / Φ_P checkpoint directories."""

    kg_config: KGConfig
    reasoner_dir: Path
    planner_dir: Path
    kg_dir: Path | None  # the directory holding kg_config.json, when the layout has one


def _is_checkpoint(path: Path) -> bool:
    return (path / "config.json").is_file()


def resolve(path: Path | str) -> PolicyDir:
    """Find a policy's parts under ``path`` (any layout of the module docstring).

    Raises:
        FileNotFoundError: no layout is there (the message lists what was looked for).
        ValueError: a kg_config.json or stage.json that is corrupt or names unknown KGConfig fields.
    """
    root = Path(path).resolve()
    exported = sorted((int(p.parent.name[4:]), p) for p in root.glob("seed*/policy")
                      if p.parent.name[4:].isdigit() and (p / KG_CONFIG_FILE).is_file())
    if exported and not (root / KG_CONFIG_FILE).is_file():
        root = exported[0][1]  # a pipeline output folder: its first seed's exported policy
    if (root / KG_CONFIG_FILE).is_file() and (root / "reasoner").is_dir():
        return PolicyDir(KGConfig.from_json_file(root / KG_CONFIG_FILE), root / "reasoner", root / "planner", root)
    if all((root / part / "final").is_dir() for part in PARTS):
        stage = root / "reasoner" / "stage.json"
        kg: dict[str, Any] = {}
        if stage.is_file():
            kg = json.loads(stage.read_text()).get("config", {}).get("kg", {}) or {}
        return PolicyDir(KGConfig.from_dict(kg, str(stage)), root / "reasoner" / "final", root / "planner" / "final",
                         None)
    if all(_is_checkpoint(root / part) for part in PARTS):
        return PolicyDir(KGConfig(), root / "reasoner", root / "planner", None)
    raise FileNotFoundError(
        f"{root}: not a DederPolicy directory ({KG_CONFIG_FILE} + reasoner/ + planner/), a pipeline output "
        "folder (seed<N>/policy), one seed of a pipeline run (reasoner/final + planner/final) nor a pair of "
        "reasoner/ + planner/ checkpoints; train one with `deder pipeline`"
    )


def load_policy(path: Path | str, constrained: bool = False) -> Any:
    """The in-process DederPolicy over the parts under ``path`` (the same parts the nodes load)."""
    from deder_planner_node.modeling_planner import PlanningPolicy
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.evaluation.deder_policy import DederPolicy, deder_kg_factory

    parts = resolve(path)
    return DederPolicy(ReasoningPolicy.from_pretrained(parts.reasoner_dir),
                       PlanningPolicy.from_pretrained(parts.planner_dir),
                       deder_kg_factory(parts.kg_config), constrained=constrained)


def write_kg_config(directory: Path, kg_config: KGConfig) -> Path:
    """``directory/kg_config.json`` (sorted keys, so the same config gives the same bytes)."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / KG_CONFIG_FILE
    path.write_text(json.dumps(kg_config.to_dict(), indent=2, sort_keys=True))
    return path


def write_policy_dir(root: Path, reasoner: Any, planner: Any, kg_config: KGConfig) -> Path:
    """Save a DederPolicy directory: both save_pretrained checkpoints and the KG config."""
    root.mkdir(parents=True, exist_ok=True)
    reasoner.save_pretrained(root / "reasoner")
    planner.save_pretrained(root / "planner")
    write_kg_config(root, kg_config)
    return root


def policy_parts(run_dir: Path, round_index: int) -> tuple[Path, Path]:
    """(Φ_R, Φ_P) final checkpoints of one training seed of a run after ``round_index`` aggregation rounds."""
    base = run_dir if round_index == 0 else run_dir / f"round{round_index}"
    return base / "reasoner" / "final", base / "planner" / "final"


def export_policy(run_dir: Path, kg_config: KGConfig, round_index: int = 0) -> Path:
    """``run_dir/policy``: a DederPolicy directory of one training seed (the KG config, and links to the
    final Φ_R and Φ_P checkpoints of its last aggregation round)."""
    policy = run_dir / "policy"
    write_kg_config(policy, kg_config)
    for part, target in zip(PARTS, policy_parts(run_dir, round_index), strict=True):
        link = policy / part
        if link.is_symlink() or link.exists():
            link.unlink()
        link.symlink_to(Path("..") / target.relative_to(run_dir), target_is_directory=True)
    return policy
