"""The serving contract: ``serving.json`` in every exported policy folder says how the policy was scored, and
everything that serves it (kg_node, reasoner_node and planner_node, ``deder eval`` / ``games`` / ``compare``
/ ``up``, the launch file) takes its defaults from it, so a robot gets what was measured.

One key per switch, spelled the same in serving.json, in the node parameter and in the CLI flag (``-`` for
``_``; a bool switch's flag takes ``on|off``):

================  ==============================================================  ==================
key               what                                                            node parameter of
================  ==============================================================  ==================
constrained       Φ_P's decoding limited to the plan grammar over the KG's objects  planner_node
afford            with ``constrained``, only the plans the KG affords now           planner_node
goal_filter       of those, only the plans the goal calls for                      planner_node
pinned_steps      where the KG pins the expert's next plan down, only that         planner_node
end_check         no End before the KG shows the goal done                         planner_node
goal_words        Φ_R's goal rationale made to agree with the instruction's words  planner_node
num_beams         Φ_P's beams (null: the checkpoint's PlannerConfig)               planner_node
guard             the no-progress guard (KnowledgeGraph.avoid; End only on Φ_R's)  planner_node
search_memory     the guard's search memory (no going back to searched places)     kg_node
translate_goal    a human instruction read as a goal template                      kg_node
seen_goal         a lamp or receptacle the words leave open, from the room         kg_node
goal_reader       what reads a human instruction: rules, or a learned reader folder  kg_node
executor          how a type-level plan is grounded in the environment             the simulator
max_steps         the episode step cap                                              kg_node, the simulator
================  ==============================================================  ==================

The rule switches (afford, goal_filter, pinned_steps, end_check, goal_words, guard, search_memory,
translate_goal, seen_goal) are deder_msgs_py.rule_registry's rules; ``--rules all|none|NAME,...`` sets them
all at once (``Serving.with_rules``). ``seeds`` records where the policy came from (its training seed, the data seed, the evaluation seeds it was
scored with); it changes nothing at run time. Plain logic, no rclpy, no torch.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from deder_msgs_py.rule_registry import RULE_NAMES, parse_rules, rules_text

SERVING_FILE = "serving.json"
FORMAT = "deder-serving/1"
EXECUTORS = ("agent", "oracle")  # the simulator's grounding of type-level plans (training/deder_training/sim/plan_executor.py)
SWITCHES = ("constrained", *RULE_NAMES)  # on|off on the CLI
DEFAULT_MAX_STEPS = 50  # ALFWorld's cap (alfworld/configs/base_config.yaml, max_steps: 50)


class ServingError(ValueError):
    """A serving.json (or an override of one) that cannot be served; the message names the file and key."""


@dataclass(frozen=True)
class Serving:
    """What a policy is served with (the module docstring's table); the defaults are the scored default."""

    constrained: bool = True
    """Φ_P's decoding limited to the plan grammar (Table A.6) over the objects in the KG (off: free
    decoding)"""
    afford: bool = True
    """with constrained decoding, only the plans the KG affords now (what is where, where the agent is, what
    it holds; not in the paper); off: any grammatical plan over the KG's objects"""
    goal_filter: bool = True
    """with afford, only the plans the goal calls for: pick up only its objects, put them only where it puts
    them, state changes only as it asks (not in the paper)"""
    pinned_steps: bool = True
    """with the goal filter, where the KG pins the expert's next plan down, only that plan (not in the paper)"""
    end_check: bool = True
    """with afford, no End before the KG shows Φ_R's sub-goal and goal done (not in the paper)"""
    goal_words: bool = True
    """Φ_R's goal rationale made to agree with a human instruction's words (not in the paper)"""
    num_beams: int | None = None
    """Φ_P's beams (null: the checkpoint's PlannerConfig)"""
    guard: bool = True
    """Φ_P's no-progress guard (never repeat a plan that changed nothing or that closes a cycle, never End
    unless Φ_R's next-action rationale says so); off is the paper's plain beam argmax"""
    search_memory: bool = True
    """the guard's search memory: no GotoLocation that can only go back to receptacles already looked into
    for nothing the task names (not in the paper)"""
    translate_goal: bool = True
    """a human instruction is read as the goal template Φ_R's first goal rationale grounds to, and the
    episode goes on with that goal as its task (not in the paper; a templated task is its own goal)"""
    seen_goal: bool = True
    """a goal's lamp or receptacle the words leave open taken from the types the room shows (not in the
    paper)"""
    goal_reader: str = "rules"
    """what reads a human instruction as the goal, with translate_goal: rules (the word rules over Φ_R's
    goal rationale) or a learned goal reader's folder, relative to the policy folder (deder goals train;
    docs/goal_reader.md)"""
    executor: str = "agent"
    """how the simulator grounds a type-level plan: agent (what the agent observed and the goal it holds, as
    a robot's skill layer can) or oracle (the environment's goal and placement, for comparison)"""
    max_steps: int = DEFAULT_MAX_STEPS
    """the episode step cap: the most plans an episode (a /deder/run_task goal that sets none) issues"""
    seeds: dict = field(default_factory=dict, compare=False)
    """where the policy came from (training seed, data seed, evaluation seeds); changes nothing at run time"""

    def __post_init__(self) -> None:
        self.check("Serving")

    def check(self, source: str) -> None:
        """ServingError naming ``source`` and the key for a value of the wrong type or out of range."""
        for key in SWITCHES:
            if not isinstance(getattr(self, key), bool):
                raise ServingError(f"{source}: {key!r} must be true or false, got {getattr(self, key)!r}")
        beams = self.num_beams
        if beams is not None and (isinstance(beams, bool) or not isinstance(beams, int) or beams < 1):
            raise ServingError(f"{source}: 'num_beams' must be a positive integer or null, got {beams!r}")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise ServingError(f"{source}: 'max_steps' must be a positive integer, got {self.max_steps!r}")
        if not isinstance(self.goal_reader, str) or not self.goal_reader.strip():
            raise ServingError(f"{source}: 'goal_reader' must be 'rules' or a reader folder, got {self.goal_reader!r}")
        if self.executor not in EXECUTORS:
            raise ServingError(f"{source}: 'executor' must be one of {list(EXECUTORS)}, got {self.executor!r}")
        if not isinstance(self.seeds, dict):
            raise ServingError(f"{source}: 'seeds' must be an object, got {self.seeds!r}")

    def to_dict(self) -> dict[str, Any]:
        """The serving.json form (``format`` first)."""
        return {"format": FORMAT, **asdict(self)}

    @classmethod
    def from_dict(cls, data: Any, source: str = "serving.json") -> Serving:
        """Parse the serving.json form; ServingError for another format, an unknown key or a bad value."""
        if not isinstance(data, dict):
            raise ServingError(f"{source}: expected a JSON object, got {type(data).__name__}")
        if data.get("format") != FORMAT:
            raise ServingError(f"{source}: 'format' must be {FORMAT!r}, got {data.get('format')!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known - {"format"})
        if unknown:
            raise ServingError(f"{source}: unknown keys {unknown} (known: {sorted(known)})")
        try:
            return cls(**{k: v for k, v in data.items() if k != "format"})
        except ServingError as err:  # name the file, not the class
            raise ServingError(f"{source}{str(err)[len('Serving'):]}") from None

    def overridden(self, overrides: dict[str, Any] | None, source: str = "override") -> tuple[Serving, dict[str, Any]]:
        """This serving with ``overrides`` applied (None values are ignored) and the overrides that change
        something; ServingError for an unknown key or a bad value."""
        given = {k: v for k, v in (overrides or {}).items() if v is not None}
        unknown = sorted(set(given) - {f.name for f in fields(self)} - {"seeds"})
        if unknown:
            raise ServingError(f"{source}: unknown serving keys {unknown}")
        changed = {k: v for k, v in given.items() if getattr(self, k) != v}
        try:
            return (replace(self, **changed) if changed else self), changed
        except ServingError as err:
            raise ServingError(f"{source}{str(err)[len('Serving'):]}") from None

    def rules(self) -> dict[str, bool]:
        """Every rule's switch (deder_msgs_py.rule_registry)."""
        return {name: getattr(self, name) for name in RULE_NAMES}

    def with_rules(self, spec: str) -> Serving:
        """This serving with ``--rules`` ``spec`` (``all`` | ``none`` | ``NAME,...``) applied (ValueError: bad spec)."""
        return replace(self, **parse_rules(spec))

    def goal_rules(self) -> frozenset[str]:
        """The rules goal_affordance.goal_afford applies (rule_registry.GOAL_RULES) that are on."""
        from deder_msgs_py.rule_registry import GOAL_RULES

        return frozenset(name for name in GOAL_RULES if getattr(self, name))

    def factory_kwargs(self) -> dict[str, Any]:
        """The in-process policy's keywords (deder_training.evaluation.harness.checkpoints_factory)."""
        return {"constrained": self.constrained, "afford": self.afford, "guard": self.guard,
                "search_memory": self.search_memory, "translate_goal": self.translate_goal,
                "num_beams": self.num_beams, "goal_rules": self.goal_rules(), "seen_goal": self.seen_goal}

    def describe(self) -> str:
        """One line: what is served."""
        if self.constrained:
            decoding = "grammar"
        else:
            decoding = "free decoding"
        beams = f"{self.num_beams} beams" if self.num_beams else "the checkpoint's beams"
        reader = "" if self.goal_reader == "rules" else f", goal reader {self.goal_reader}"
        return (f"{decoding}, {beams}, rules {rules_text(self.rules())}{reader}, "
                f"{self.executor} executor, {self.max_steps} steps")


def serving_line(who: str, where: str | Path, serving: Serving, overrides: dict[str, Any]) -> str:
    """The one line each command and node prints at start: ``<who>: serving <where>: ...; overrides: ...``."""
    told = ", ".join(f"{k}={json.dumps(v)}" for k, v in sorted(overrides.items())) or "none"
    return f"{who}: serving {where}: {serving.describe()}; overrides: {told}"


def read_serving(policy_dir: str | Path) -> Serving:
    """``<policy_dir>/serving.json``.

    Raises:
        FileNotFoundError: no serving.json there (the message says how to get one).
        ServingError: corrupt JSON, another format, unknown keys or bad values.
    """
    path = Path(policy_dir) / SERVING_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: a policy folder says how it is served in {SERVING_FILE} "
                                "(`deder pipeline` writes it; `deder serving init DIR` writes the defaults)")
    try:
        data = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ServingError(f"{path}: not valid JSON ({err})") from err
    return Serving.from_dict(data, str(path))


def write_serving(policy_dir: str | Path, serving: Serving) -> Path:
    """``<policy_dir>/serving.json`` (sorted keys: the same serving gives the same bytes)."""
    path = Path(policy_dir) / SERVING_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(serving.to_dict(), indent=2, sort_keys=True) + "\n")
    return path
