"""The policy directory: the one place that resolves, loads and writes a trained DederPolicy on disk, for
``deder up``, ``deder eval`` / ``deder games``, ``deder bag``, the pipeline's export and the tests.

A **DederPolicy directory** (the one layout; ``deder pipeline`` exports one per training seed as
``<out>/seed<N>/policy``) holds::

    serving.json     how the policy was scored, which is how it is served (deder_msgs_py.serving)
    kg_config.json   the KGConfig the policy was trained with (deder_kg_node.graph.KG_CONFIG_FILE)
    reasoner/        Φ_R's save_pretrained checkpoint (deder_pretrained.policy)
    planner/         Φ_P's save_pretrained checkpoint

On the robot kg_node reads the same ``kg_config.json`` (deder_kg_node.node_config) and all three nodes the
same ``serving.json``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from deder_kg_node.graph import KG_CONFIG_FILE, KGConfig
from deder_msgs_py.serving import SERVING_FILE, Serving, read_serving, write_serving

PARTS = ("reasoner", "planner")
LAYOUT = f"{SERVING_FILE} + {KG_CONFIG_FILE} + reasoner/ + planner/"


@dataclass(frozen=True)
class PolicyDir:
    """Where one trained policy's parts are: its serving contract, its KG config and the Φ_R / Φ_P
    checkpoint directories."""

    root: Path
    serving: Serving
    kg_config: KGConfig

    @property
    def reasoner_dir(self) -> Path:
        return self.root / "reasoner"

    @property
    def planner_dir(self) -> Path:
        return self.root / "planner"

    @property
    def kg_dir(self) -> Path:
        """The directory holding kg_config.json (the policy directory itself)."""
        return self.root


def _is_checkpoint(path: Path) -> bool:
    return (path / "config.json").is_file()


def _old_layout(root: Path) -> str | None:
    """What an old layout is there, with the DederPolicy directory to give instead (None: no old layout)."""
    exported = sorted(p for p in root.glob("seed*/policy") if (p / KG_CONFIG_FILE).is_file())
    if exported:
        return f"a `deder pipeline` output folder; give one seed's policy instead, e.g. {exported[0]}"
    if all((root / part / "final").is_dir() for part in PARTS):
        return f"one training seed of a pipeline run; its exported policy is {root / 'policy'}"
    if all(_is_checkpoint(root / part) for part in PARTS):
        missing = [name for name in (SERVING_FILE, KG_CONFIG_FILE) if not (root / name).is_file()]
        return (f"a policy folder without {' and '.join(missing)} (exported before serving.json existed); "
                f"`deder serving init {root}` writes the scored defaults")
    return None


def resolve(path: Path | str) -> PolicyDir:
    """The DederPolicy directory at ``path`` (the one layout of the module docstring).

    Raises:
        FileNotFoundError: ``path`` is not a DederPolicy directory (an old layout is named, with what to
            give instead).
        ValueError: a serving.json or kg_config.json that is corrupt or names unknown fields.
    """
    root = Path(path).resolve()
    if all((root / name).is_file() for name in (SERVING_FILE, KG_CONFIG_FILE)) and all(
            (root / part).is_dir() for part in PARTS):
        return PolicyDir(root, read_serving(root), KGConfig.from_json_file(root / KG_CONFIG_FILE))
    old = _old_layout(root)
    if old:
        raise FileNotFoundError(f"{root}: {old} (a DederPolicy directory holds {LAYOUT})")
    raise FileNotFoundError(f"{root}: not a DederPolicy directory ({LAYOUT}); train one with `deder pipeline`, "
                            "whose output holds seed<N>/policy")


def served(path: Path | str, overrides: dict[str, Any] | None = None) -> tuple[PolicyDir, Serving, dict[str, Any]]:
    """The policy at ``path``, the serving in force (its serving.json with ``overrides`` applied: None
    values keep the file's) and the overrides that changed something."""
    parts = resolve(path)
    serving, changed = parts.serving.overridden(overrides, f"overriding {parts.root / SERVING_FILE}")
    return parts, serving, changed


def goal_reader_of(root: Path, serving: Any) -> Any:
    """The learned goal reader ``serving.goal_reader`` names under the policy folder ``root`` (None: the
    word rules). ValueError naming the folder: not a readable reader."""
    from deder_kg_node.goal_reader import served_reader

    return served_reader(root, serving.goal_reader)


def load_policy(path: Path | str, **overrides: Any) -> Any:
    """The in-process DederPolicy over the parts under ``path``, served as its serving.json says (the same
    parts and settings the nodes load); ``overrides``: serving keys to change."""
    from deder_planner_node.modeling_planner import PlanningPolicy
    from deder_reasoner_node.modeling_reasoner import ReasoningPolicy

    from deder_training.evaluation.deder_policy import DederPolicy, deder_kg_factory

    parts, serving, _ = served(path, overrides)
    planner = PlanningPolicy.from_pretrained(parts.planner_dir)
    planner.config.avoid_futile_repeat = serving.guard
    if serving.num_beams is not None:
        planner.config.num_beams = serving.num_beams
    return DederPolicy(ReasoningPolicy.from_pretrained(parts.reasoner_dir), planner,
                       deder_kg_factory(parts.kg_config, serving.search_memory, serving.seen_goal),
                       constrained=serving.constrained, afford=serving.afford, translate_goal=serving.translate_goal,
                       goal_rules=serving.goal_rules(), goal_reader=goal_reader_of(parts.root, serving))


def write_kg_config(directory: Path, kg_config: KGConfig) -> Path:
    """``directory/kg_config.json`` (sorted keys, so the same config gives the same bytes)."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / KG_CONFIG_FILE
    path.write_text(json.dumps(kg_config.to_dict(), indent=2, sort_keys=True))
    return path


def write_policy_dir(root: Path, reasoner: Any, planner: Any, kg_config: KGConfig,
                     serving: Serving | None = None) -> Path:
    """Save a DederPolicy directory: both save_pretrained checkpoints, the KG config and the serving
    contract (``serving``; None: the scored defaults)."""
    root.mkdir(parents=True, exist_ok=True)
    reasoner.save_pretrained(root / "reasoner")
    planner.save_pretrained(root / "planner")
    write_kg_config(root, kg_config)
    write_serving(root, serving or Serving())
    return root


def policy_parts(run_dir: Path, round_index: int) -> tuple[Path, Path]:
    """(Φ_R, Φ_P) final checkpoints of one training seed of a run after ``round_index`` aggregation rounds."""
    base = run_dir if round_index == 0 else run_dir / f"round{round_index}"
    return base / "reasoner" / "final", base / "planner" / "final"


def export_policy(run_dir: Path, kg_config: KGConfig, serving: Serving, round_index: int = 0,
                  reader: Path | None = None) -> Path:
    """``run_dir/policy``: a DederPolicy directory of one training seed (the KG config, the serving contract
    it is scored with, and links to the final Φ_R and Φ_P checkpoints of its last aggregation round; with
    ``reader``, ``goal_reader``: a link to that goal reader folder, relative to the policy folder)."""
    policy = run_dir / "policy"
    write_kg_config(policy, kg_config)
    write_serving(policy, serving)
    if reader is not None:
        _link(policy / "goal_reader", reader)
    for part, target in zip(PARTS, policy_parts(run_dir, round_index), strict=True):
        _link(policy / part, Path("..") / target.relative_to(run_dir))
    return policy


def _link(link: Path, target: Path) -> None:
    if link.is_symlink() or link.exists():
        link.unlink()
    link.symlink_to(target, target_is_directory=True)
