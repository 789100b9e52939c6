"""The nodes' side of the serving contract (deder_msgs_py.serving): each node reads the ``serving.json`` of
the policy folder it serves, declares the serving keys it applies as parameters whose defaults are the
file's, and logs at start-up one line of what it serves, with every parameter that overrides the file.
Plain logic, no rclpy."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from deder_msgs_py.attribute_docs import field_docs
from deder_msgs_py.rule_registry import RULE_NAMES, parse_rules
from deder_msgs_py.serving import SERVING_FILE, Serving, read_serving, serving_line  # noqa: F401 - serving_line for launch files

from deder_ros_common.param_spec import ParamSpec, boolean, positive_int

# Where each node finds its checkpoint in a DederPolicy directory (None: the directory itself), for deder up
# and the launch file alike.
NODE_CHECKPOINTS = {"kg_node": None, "reasoner_node": "reasoner", "planner_node": "planner"}

# The serving keys each node applies (the simulator applies the executor and the step cap itself).
NODE_KEYS = {
    "kg_node": ("search_memory", "translate_goal", "seen_goal", "max_steps", "goal_reader"),
    "reasoner_node": (),
    "planner_node": ("constrained", "afford", "goal_filter", "pinned_steps", "end_check", "goal_words", "num_beams",
                     "guard"),
}

#: A serving key's parameter description: its Serving field's docstring (the help of its CLI flag too).
DESCRIPTIONS = field_docs(Serving)


def _text(value: Any) -> str | None:
    """Validator: a non-empty string (goal_reader: rules or a reader folder)."""
    return None if isinstance(value, str) and value.strip() else f"expected 'rules' or a folder, got {value!r}"


def _rules_spec(value: Any) -> str | None:
    if not isinstance(value, str):
        return "expected all, none or a comma-separated list of rule names"
    if not value:
        return None
    try:
        parse_rules(value)
    except ValueError as err:
        return str(err)
    return None


RULES_PARAM = ParamSpec("", _rules_spec, "all | none | NAME,...: sets every rule switch of this node at once "
                        "(deder_msgs_py.rule_registry; a named rule on, the others off); '' (the default): each "
                        "switch's own parameter, the policy's serving.json")


def node_rules(node: str) -> tuple[str, ...]:
    """The rule switches ``node`` applies."""
    return tuple(key for key in NODE_KEYS[node] if key in RULE_NAMES)


def effective(node: str, params: dict[str, Any]) -> dict[str, Any]:
    """``params`` with a non-empty ``rules`` parameter expanded into the node's rule switches (it wins over
    them); what the node applies."""
    spec = params.get("rules", "")
    if not spec:
        return params
    switches = parse_rules(spec)
    return {**params, **{key: switches[key] for key in node_rules(node)}}


def node_checkpoints(policy_dir: str | Path) -> dict[str, str]:
    """The ``checkpoint`` parameter of each node serving the DederPolicy directory ``policy_dir``."""
    root = Path(policy_dir)
    return {node: str(root if sub is None else root / sub) for node, sub in NODE_CHECKPOINTS.items()}


def load_serving(policy_dir: str | Path) -> tuple[Serving, str]:
    """The serving of the policy folder ``policy_dir`` and where it came from: its serving.json, or the
    scored defaults when the folder has none (a bare checkpoint).

    Raises:
        ServingError: a serving.json that is corrupt, of another format or with bad values (a ValueError).
    """
    folder = Path(policy_dir) if str(policy_dir) else Path()
    if str(policy_dir) and (folder / SERVING_FILE).is_file():
        return read_serving(folder), str((folder / SERVING_FILE).resolve())
    return Serving(), f"{folder.resolve() if str(policy_dir) else 'no policy folder'} (no {SERVING_FILE}: the defaults)"


def serving_specs(node: str, serving: Serving, fallback: dict[str, Any] | None = None) -> dict[str, ParamSpec]:
    """The parameters of the serving keys ``node`` applies, their defaults ``serving``'s (a key serving
    leaves open, ``num_beams`` null, takes ``fallback``'s: the checkpoint's own)."""
    specs = {}
    for key in NODE_KEYS[node]:
        default = getattr(serving, key)
        if default is None:
            default = (fallback or {})[key]
        check = positive_int if key in ("num_beams", "max_steps") else _text if key == "goal_reader" else boolean
        specs[key] = ParamSpec(default, check, f"{DESCRIPTIONS.get(key, key)} (default: the policy's {SERVING_FILE})")
    if node_rules(node):
        specs["rules"] = RULES_PARAM
    return specs


def overrides(node: str, serving: Serving, params: dict[str, Any]) -> dict[str, Any]:
    """The parameters of ``node`` that differ from ``serving`` (a key serving leaves open never does)."""
    params = effective(node, params)
    return {key: params[key] for key in NODE_KEYS[node]
            if getattr(serving, key) is not None and params[key] != getattr(serving, key)}


def startup_line(node: str, source: str, serving: Serving, params: dict[str, Any]) -> str:
    """The line a node logs at start-up: what it serves, from where, and its overrides."""
    changed = overrides(node, serving, params)
    params = effective(node, params)
    filled = {key: params[key] for key in NODE_KEYS[node] if getattr(serving, key) is None}
    served, _ = serving.overridden({**filled, **changed})
    return serving_line(node, source, served, changed)
