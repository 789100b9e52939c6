"""kg_node's parameters and the KG configuration it serves: the ``kg_config.json`` a checkpoint was trained
with, and V's knobs declared from it. Plain logic, no rclpy."""

from __future__ import annotations

import hashlib
from dataclasses import replace
from pathlib import Path

from deder_ros_common.param_spec import ParamSpec, positive_float, positive_int
from deder_ros_common.serving_params import load_serving, serving_specs, startup_line

from deder_kg_node.graph import KG_CONFIG_FILE, KGConfig
from deder_kg_node.retrieval import DEFAULT_DELTA

PARAMETERS = {
    "checkpoint": ParamSpec("", lambda v: None if isinstance(v, str) else "expected a path",
                            f"DederPolicy checkpoint dir whose {KG_CONFIG_FILE} to use ('' = KGConfig defaults)",
                            read_only=True),
    "plan_timeout_s": ParamSpec(10.0, positive_float, "how long observation t waits for plan t-1"),
    "max_pending": ParamSpec(64, positive_int, "observations queued before the oldest are dropped"),
    "diagnostics_period_s": ParamSpec(1.0, positive_float, "period of /diagnostics reports"),
    "outcome_grace_s": ParamSpec(2.0, positive_float,
                                 "after End or the last allowed plan, how long a /deder/run_task goal waits for /deder/report_outcome"),
}


def _cosine(value: object) -> str | None:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and -1.0 <= value <= 1.0
    return None if ok else f"expected a cosine threshold in [-1, 1], got {value!r}"


def retrieval_parameters(config: KGConfig) -> dict[str, ParamSpec]:
    """V's knobs, declared after loading so their defaults are the checkpoint's KG config."""
    # δ = None in a KGConfig means "the encoder's default"; a ROS parameter needs the number itself,
    # and V gives the same result for None and that number.
    delta = config.delta if config.delta is not None else DEFAULT_DELTA.get(config.encoder, 0.3)
    return {
        "delta": ParamSpec(float(delta), _cosine, "retrieval threshold δ of V (default: the checkpoint's)"),
        "top_k": ParamSpec(config.top_k, positive_int, "most triples retrieved (default: the checkpoint's)"),
        "encoder": ParamSpec(config.encoder, lambda v: None if v in ("minilm", "lexical") else f"expected minilm|lexical, got {v!r}",
                             "relevance encoder of V (default: the checkpoint's)", read_only=True),
    }


def load_kg_config(checkpoint: str) -> tuple[KGConfig, str]:
    """The KGConfig training used (``<checkpoint>/kg_config.json``) and its identity string.

    Raises:
        FileNotFoundError / ValueError: missing directory or file, bad JSON, unknown or invalid fields.
    """
    if not checkpoint:
        return KGConfig(), "kg-config-defaults"
    path = Path(checkpoint) / KG_CONFIG_FILE
    if not Path(checkpoint).is_dir():
        raise FileNotFoundError(f"checkpoint directory {checkpoint!r} does not exist")
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing; not a DederPolicy checkpoint")
    config = KGConfig.from_json_file(path)
    if config.reasoner_input != "subgraph":  # /deder/kg carries triples; the ablation runs in-process only
        raise ValueError(f"{path}: reasoner_input={config.reasoner_input!r} is an in-process ablation; "
                         "kg_node serves the subgraph (reasoner_input='subgraph')")
    text = path.read_text()
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    return config, f"{Path(checkpoint).resolve()}@{digest}"


def runtime_config(base: KGConfig, params: dict) -> KGConfig:
    """The KG config in force: the checkpoint's, with V's runtime parameters (δ, top_k, encoder) applied."""
    return replace(base, delta=float(params["delta"]), top_k=params["top_k"], encoder=params["encoder"])


def declare_served(node, params: dict) -> tuple[KGConfig, str, str]:
    """Read the checkpoint's KG config and serving.json and declare what follows from them: V's knobs and
    the serving keys kg_node applies (search_memory, translate_goal, max_steps), their defaults the
    policy folder's. Returns (the KG config, its identity, the start-up line of what is served).

    Raises:
        StartupError: a missing or corrupt kg_config.json or serving.json, or a bad parameter value.
    """
    from deder_ros_common.entry import StartupError
    from deder_ros_common.parameters import declare_parameters

    from deder_kg_node.embeddings import make_encoder
    from deder_kg_node.goal_reader import served_reader

    try:
        config, identity = load_kg_config(params["checkpoint"])
        serving, source = load_serving(params["checkpoint"])
        declare_parameters(node, {**retrieval_parameters(config), **serving_specs("kg_node", serving)}, params)
        make_encoder(params["encoder"])  # load E(.) now: a missing MiniLM fails start-up, not step 0
        served_reader(params["checkpoint"], params["goal_reader"])  # and a missing or corrupt goal reader
    except (OSError, ValueError, TypeError, RuntimeError) as err:
        raise StartupError(f"KG configuration from checkpoint {params['checkpoint']!r}: {err}") from err
    return config, identity, startup_line("kg_node", source, serving, params)
