"""`make lint`'s import contract (tools/check_layering.py, docs/architecture.md): the packages import only
the layers below them, no import cycle, unique module names, short files; and the checker finds each kind
of violation, with its file and line, in a small tree made to break it."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_SPEC = importlib.util.spec_from_file_location("check_layering", ROOT / "tools" / "check_layering.py")
layering = importlib.util.module_from_spec(_SPEC)
sys.modules[_SPEC.name] = layering  # dataclasses look their module up by name
_SPEC.loader.exec_module(layering)

# *_node.py files still over MAX_NODE_LINES, each with why. Take a file out once it is short: its case then
# fails if it grows again.
OVER_NODE_LIMIT: dict[str, str] = {}


def _node_files() -> list:
    return [pytest.param(s, id=s.rel, marks=pytest.mark.xfail(strict=False, reason=OVER_NODE_LIMIT[s.path.name]))
            if s.path.name in OVER_NODE_LIMIT else pytest.param(s, id=s.rel)
            for s in layering.sources(ROOT) if s.path.name.endswith("_node.py")]


def test_the_tree_keeps_the_layering() -> None:
    """Layers, cycles, unique names and the 350-line limit over src/, training/, benchmarks/, tools/."""
    found = layering.check(ROOT)
    assert not found, "\n".join(map(str, found))


@pytest.mark.parametrize("source", _node_files())
def test_node_file_is_at_most_150_lines(source) -> None:
    found = layering.node_length_violations([source])
    assert not found, "\n".join(map(str, found))


def test_the_node_files_are_found() -> None:
    names = {s.path.name for s in layering.sources(ROOT) if s.path.name.endswith("_node.py")}
    assert {"kg_node.py", "reasoner_node.py", "planner_node.py"} <= names


def _write(root: Path, rel: str, text: str) -> None:
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


@pytest.fixture
def tree(tmp_path: Path) -> Path:
    """A tree that keeps every rule: messages below the task logic below a node, training above all."""
    for pkg in ("deder_msgs_py", "deder_task", "deder_kg_node"):
        _write(tmp_path, f"src/{pkg}/{pkg}/__init__.py", "")
    _write(tmp_path, "src/deder_msgs_py/deder_msgs_py/prompts.py", "import json\n")
    _write(tmp_path, "src/deder_task/deder_task/goals.py", "from deder_msgs_py.prompts import json\n")
    _write(tmp_path, "src/deder_kg_node/deder_kg_node/kg_node.py", "from deder_task import goals\n")
    _write(tmp_path, "src/deder_kg_node/test/test_kg.py", "import deder_training\n")  # tests are exempt
    _write(tmp_path, "training/deder_training/__init__.py", "")
    _write(tmp_path, "training/deder_training/run.py", "import deder_kg_node.kg_node\n")
    assert layering.check(tmp_path) == []
    return tmp_path


def test_a_layer_violation_is_reported_with_its_line(tree: Path) -> None:
    _write(tree, "src/deder_msgs_py/deder_msgs_py/prompts.py", "import json\n\n\ndef f():\n    from deder_task import goals\n")
    _write(tree, "src/deder_task/deder_task/grounding.py", "import deder_kg_node.kg_node\n")
    _write(tree, "src/deder_kg_node/deder_kg_node/other.py", "x = 1\nfrom deder_training import run\n")
    found = {(v.path, v.line) for v in layering.check(tree) if "may import" in v.message}
    assert found == {("src/deder_msgs_py/deder_msgs_py/prompts.py", 5), ("src/deder_task/deder_task/grounding.py", 1),
                     ("src/deder_kg_node/deder_kg_node/other.py", 2)}


def test_a_node_package_may_not_import_another(tree: Path) -> None:
    _write(tree, "src/deder_planner_node/deder_planner_node/__init__.py", "")
    _write(tree, "src/deder_planner_node/deder_planner_node/facts.py", "from deder_kg_node import kg_node\n")
    (violation,) = layering.check(tree)
    assert (violation.path, violation.line) == ("src/deder_planner_node/deder_planner_node/facts.py", 1)
    assert "deder_planner_node imports deder_kg_node" in violation.message


def test_an_import_cycle_is_reported_even_inside_a_function(tree: Path) -> None:
    _write(tree, "training/deder_training/a.py", "from deder_training.b import g\n")
    _write(tree, "training/deder_training/b.py", "def g():\n    from deder_training import a\n")
    found = layering.check(tree)
    assert {(v.path, v.line) for v in found} == {("training/deder_training/a.py", 1), ("training/deder_training/b.py", 2)}
    assert all("deder_training.a <-> deder_training.b" in v.message for v in found)


def test_a_relative_import_counts(tree: Path) -> None:
    _write(tree, "src/deder_task/deder_task/goals.py", "from . import grounding\n")
    _write(tree, "src/deder_task/deder_task/grounding.py", "from .goals import x\n")
    assert {v.path for v in layering.check(tree)} == {"src/deder_task/deder_task/goals.py",
                                                      "src/deder_task/deder_task/grounding.py"}


def test_a_shared_module_name_is_reported_for_each_file(tree: Path) -> None:
    _write(tree, "training/deder_training/sim/__init__.py", "")
    _write(tree, "training/deder_training/sim/goals.py", "")
    _write(tree, "src/deder_kg_node/launch/goals.launch.py", "")  # launch files aside
    found = layering.check(tree)
    assert {(v.path, v.line) for v in found} == {("src/deder_task/deder_task/goals.py", 1),
                                                 ("training/deder_training/sim/goals.py", 1)}


def test_long_files_are_reported(tree: Path) -> None:
    _write(tree, "training/deder_training/long.py", "x = 1\n" * 351)
    _write(tree, "src/deder_kg_node/deder_kg_node/kg_node.py", "x = 1\n" * 151)
    (long,) = layering.check(tree)
    assert (long.path, long.line) == ("training/deder_training/long.py", 351) and "351 lines" in long.message
    (node,) = layering.node_length_violations(layering.sources(tree))
    assert (node.path, node.line) == ("src/deder_kg_node/deder_kg_node/kg_node.py", 151)


def test_the_script_exits_1_on_a_violation(tree: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert layering.main([str(tree)]) == 0
    _write(tree, "src/deder_msgs_py/deder_msgs_py/bad.py", "import deder_task\n")
    assert layering.main([str(tree)]) == 1
    assert "src/deder_msgs_py/deder_msgs_py/bad.py:1: deder_msgs_py imports deder_task" in capsys.readouterr().out
