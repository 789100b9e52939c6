"""Flags generated from config dataclasses: one source for a field, its default and its help."""

import argparse
import dataclasses
from dataclasses import dataclass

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
    """A PipelineConfig field without a way in from `deder pipeline` is a bug (the CLI is generated from
    the dataclass; the few fields it parses itself are named here)."""
    from deder_training.commands import pipeline as command
    from deder_training.pipeline import PipelineConfig

    parsed_by_hand = {"category_sizes", "kg", "rationale_weights", "threads"}
    generated = {*command.GENERAL, *command.SCALING, *command.AGGREGATION}
    assert {f.name for f in dataclasses.fields(PipelineConfig)} == generated | parsed_by_hand
    assert not generated & parsed_by_hand
