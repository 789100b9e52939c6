"""declare_parameters and declare_once: validated at declaration and on every later set, through the same
checks, into the same live values dict."""

from __future__ import annotations

import pytest
from deder_ros_common.entry import StartupError
from deder_ros_common.param_spec import ParamSpec, positive_int
from deder_ros_common.parameters import declare_once, declare_parameters


def _set(node, name: str, value) -> bool:
    from rclpy.parameter import Parameter

    return node.set_parameters([Parameter(name, value=value)])[0].successful


def test_declare_parameters_validates_at_start_and_on_set(make_node) -> None:
    specs = {"beams": ParamSpec(3, positive_int, "beam width")}
    node = make_node()
    values = declare_parameters(node, specs)
    assert values == {"beams": 3}
    assert not _set(node, "beams", 0) and values["beams"] == 3
    assert _set(node, "beams", 5) and values["beams"] == 5
    with pytest.raises(StartupError, match="parameter 'beams': expected an integer >= 1"):
        declare_parameters(make_node(beams=0), specs)


def test_declare_once_declares_the_first_time_and_keeps_validating(make_node) -> None:
    node = make_node()
    values = declare_parameters(node, {"period": ParamSpec(1, positive_int, "a static parameter")})
    specs = {"tokens": ParamSpec(8, positive_int, "decoding budget")}
    assert declare_once(node, specs, values)["tokens"] == 8
    assert _set(node, "tokens", 4) and values["tokens"] == 4
    assert declare_once(node, {"tokens": ParamSpec(16, positive_int, "a new default")}, values)["tokens"] == 4
    assert not _set(node, "tokens", -1) and values["tokens"] == 4
    assert not _set(node, "period", 0) and values["period"] == 1  # the constructor's checks still apply
    node = make_node(tokens=0)
    values = {}
    with pytest.raises(StartupError, match="parameter 'tokens'"):
        declare_once(node, specs, values)
    assert node.has_parameter("tokens")  # declared, so it can be set and the transition retried
    assert _set(node, "tokens", 2) and declare_once(node, specs, values)["tokens"] == 2
