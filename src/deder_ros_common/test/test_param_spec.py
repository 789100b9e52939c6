"""The parameter validators (plain logic)."""

from deder_ros_common.param_spec import device_name, positive_float, positive_int


def test_validators() -> None:
    assert positive_int(3) is None and positive_int(0) and positive_int(True) and positive_int(2.0)
    assert positive_float(0.5) is None and positive_float(0) and positive_float("1")
    assert device_name("cpu") is None and device_name("cuda:1") is None and device_name("gpu")
