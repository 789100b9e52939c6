"""Flags generated from config dataclasses: one source for a field, its default and its help."""

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import pytest

from deder_training.config_cli import add_config_flags, field_docs, values_from_args


@dataclass
class Toy:
    steps: int = 3
    """Optimizer steps (100% of them)."""
    rate: float = 0.5
    """A rate."""
    name: str = "a"
    """Which one."""
    on: bool = False
    """A switch."""
    seeds: tuple[int, ...] = (0,)
    """Seeds."""


def test_flags_take_type_default_and_help_from_the_dataclass() -> None:
    parser = argparse.ArgumentParser()
    names = add_config_flags(parser, Toy, Toy(), [f.name for f in dataclasses.fields(Toy)],
                             flags={"rate": "--lr"}, choices={"name": ("a", "b")})
    assert field_docs(Toy)["steps"] == "Optimizer steps (100% of them)."
    text = parser.format_help()
    assert "Optimizer steps (100% of them). (default: 3)" in " ".join(text.split())
    args = parser.parse_args(["--steps", "7", "--lr", "0.1", "--name", "b", "--on", "--seeds", "1", "2"])
    assert Toy(**values_from_args(args, names, {})) == Toy(7, 0.1, "b", True, (1, 2))
    assert Toy(**values_from_args(parser.parse_args([]), names, {})) == Toy()
    with pytest.raises(SystemExit):
        parser.parse_args(["--name", "c"])


def test_every_pipeline_config_field_has_a_flag() -> None:
    """A PipelineConfig field, nested ones included, without a way in from `deder pipeline` is a bug (the
    CLI is generated from the dataclasses; the few fields it parses itself or leaves out are named)."""
    from deder_training.commands import pipeline_command as command
    from deder_training.pipeline import PipelineConfig

    def leaves(obj, prefix=""):
        for f in dataclasses.fields(obj):
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                yield from leaves(value, f"{prefix}{f.name}.")
            else:
                yield prefix + f.name

    # The size presets shape Φ_R and Φ_P (architecture fields); the command parses these by hand.
    parsed_by_hand = {"eval.category_sizes", "train.reasoner.rationale_weights", "threads"}
    shaped_by_size = {name for name in leaves(PipelineConfig()) if name.startswith(("train.reasoner.", "train.planner."))}
    shaped_by_size -= {"train.reasoner.prompt_length", "train.reasoner.ground_task", "train.reasoner.rationale_weights"}
    generated = set(command.GENERATED)
    assert len(generated) == len(command.GENERATED)
    assert set(leaves(PipelineConfig())) == generated | parsed_by_hand | set(command.NO_FLAG) | shaped_by_size
    assert not generated & (parsed_by_hand | set(command.NO_FLAG))
    flags = [command.flag_of(name) for name in generated]
    assert len(set(flags)) == len(flags)  # every flag names one field


def test_nested_flags_build_the_nested_config() -> None:
    """Dotted flags land in their sub-config, which checks its values; the rest keep their defaults."""
    from deder_training.commands import pipeline_command as command
    from deder_training.config_cli import with_values
    from deder_training.pipeline import PipelineConfig

    parser = argparse.ArgumentParser()
    command.register(parser.add_subparsers())
    parse = lambda *argv: command._config(parser.parse_args(["pipeline", *argv]), PipelineConfig)  # noqa: E731
    config = parse("--reasoner-steps", "9", "--prompt-length", "4", "--kg-top-k", "5", "--teacher", "local",
                   "--dagger-beta", "0.25", "--eval-limit", "3", "--seen-size", "7", "--kg-pinned", "At", "Holding")
    assert (config.train.reasoner_steps, config.train.reasoner.prompt_length) == (9, 4)
    assert (config.kg.top_k, config.kg.pinned, config.teacher.kind) == (5, ("At", "Holding"), "local")
    assert (config.dagger.beta, config.eval.limit, config.eval.category_sizes["seen"]) == (0.25, 3, 7)
    assert config.train.planner_steps == PipelineConfig().train.planner_steps == 1500
    with pytest.raises(ValueError, match="top_k"):
        with_values(PipelineConfig(), {"kg.top_k": 0})
    with pytest.raises(ValueError, match="DistillConfig has no field 'nope'"):
        with_values(PipelineConfig(), {"train.nope": 1})
    with pytest.raises(ValueError, match="no fields of its own"):
        with_values(PipelineConfig(), {"max_steps.x": 1})


@dataclass(frozen=True)
class Kinds:
    folder: Path | None = None
    """A folder."""
    out: Path = Path("out")
    """Where to write."""
    switch: bool | None = None
    """A three-state switch."""
    guard: bool = True
    """A switch that reads on|off when asked."""
    count: int = 1
    """How many."""
    json: bool = False
    """Print JSON."""
    mode: bool = True
    """A bare --mode means on."""


def test_paths_on_off_types_shown_defaults_and_options() -> None:
    from deder_training.arg_types import positive_int
    from deder_training.config_cli import add_options, names_of, options_from_args

    parser = argparse.ArgumentParser()
    names = add_options(parser, Kinds, kinds={"guard": "on|off", "mode": "on|off"}, types={"count": positive_int},
                        shown={"folder": "", "guard": "the file's"},
                        options={"json": {"action": "store_true"}, "mode": {"nargs": "?", "const": True}})
    assert tuple(names) == names_of(Kinds)
    assert options_from_args(parser.parse_args([]), Kinds) == Kinds(guard=None, mode=None)  # on|off: None unless given
    args = parser.parse_args(["--folder", "a/b", "--out", "c", "--switch", "off", "--guard", "on", "--count", "3",
                              "--json", "--mode"])
    assert options_from_args(args, Kinds) == Kinds(Path("a/b"), Path("c"), False, True, 3, True, True)
    assert parser.parse_args(["--mode", "off"]).mode is False
    for bad in (["--guard", "yes"], ["--count", "0"], ["--json", "x"], ["--no-json"]):
        with pytest.raises(SystemExit):
            parser.parse_args(bad)
    text = " ".join(parser.format_help().split())
    assert "--folder PATH A folder." in text and "A folder. (default" not in text
    assert "--guard on|off A switch that reads on|off when asked. (default: the file's)" in text
    assert "--out PATH Where to write. (default: out)" in text and "--count N How many. (default: 1)" in text


def test_a_field_config_cli_cannot_flag_is_a_type_error() -> None:
    @dataclass
    class Odd:
        table: dict = dataclasses.field(default_factory=dict)

    with pytest.raises(TypeError, match="no flag type"):
        add_config_flags(argparse.ArgumentParser(), Odd, Odd(), ["table"])


def _subparser(parser: argparse.ArgumentParser, *path: str) -> argparse.ArgumentParser:
    for name in path:
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = sub.choices[name]
    return parser


def test_every_subcommand_option_is_a_generated_flag_with_its_docstring_as_help() -> None:
    """Each options dataclass field of a subcommand is one flag of it, dest the field, help its docstring,
    default the dataclass's (the serving flags: None, serving.json decides)."""
    from deder_msgs_py.serving import Serving
    from deder_ros_common.serving_params import DESCRIPTIONS

    from deder_training.cli import build_parser
    from deder_training.commands import (
        bag_command,
        compare_command,
        data_command,
        eval_command,
        games_command,
        kg_command,
        rationales_command,
        serving_command,
        sim_command,
        up_command,
    )
    from deder_training.config_cli import names_of
    from deder_training.ros.sim_tasks import TaskOptions

    parser = build_parser()
    cases = [(("eval",), eval_command.EvalOptions), (("eval",), eval_command.ScaleOut),
             (("games",), games_command.GamesOptions), (("games",), eval_command.ScaleOut),
             (("data", "build"), data_command.BuildOptions), (("compare",), compare_command.CompareOptions),
             (("kg", "show"), kg_command.ShowOptions), (("sim", "fidelity"), sim_command.FidelityOptions),
             (("sim", "games"), sim_command.SimGamesOptions), (("serving",), serving_command.ServingOptions),
             (("up",), up_command.UpOptions), (("up",), TaskOptions), (("bag", "record"), bag_command.RecordOptions),
             (("bag", "play"), bag_command.PlayOptions), (("rationales", "build"), rationales_command.RationalesOptions)]
    record = {a.dest: a.default for a in _subparser(parser, "bag", "record")._actions}
    assert (record["tasks"], record["max_steps"]) == (bag_command.RECORD_TASKS.tasks, 30)
    for path, cls in cases:
        actions = {a.dest: a for a in _subparser(parser, *path)._actions}
        for name in names_of(cls):
            action = actions[name]
            assert action.help.startswith(field_docs(cls)[name].replace("%", "%%")), (path, name)
            default = getattr(cls(), name)
            assert action.default == (list(default) if isinstance(default, tuple) else default), (path, name)
    for path in (("eval",), ("games",)):
        actions = {a.dest: a for a in _subparser(parser, *path)._actions}
        for key in eval_command.SERVING_FLAGS:
            assert actions[key].default is None and actions[key].help.startswith(field_docs(Serving)[key]), key
            assert DESCRIPTIONS[key] == field_docs(Serving)[key]  # the node parameter's description too
    assert _subparser(parser, "eval").parse_args(["--constrained"]).constrained is True
    assert _subparser(parser, "eval").parse_args(["--constrained", "off", "--guard", "off"]).guard is False
