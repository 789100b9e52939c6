"""LocalHandoff: off unless enabled (the three-process nodes keep to DDS), hands a payload to every
receiver of its topic, forgets a disconnected one; HandedTags remembers what was handed to drop its copy."""

from deder_ros_common.local_handoff import HandedTags, LocalHandoff


def test_off_until_enabled_then_every_receiver_gets_the_payload() -> None:
    bus, got = LocalHandoff(), []
    assert not bus.connect("/deder/kg", got.append) and bus.deliver("/deder/kg", "kg 0") == 0 and got == []
    bus.enable()
    first, second = [], []
    assert bus.connect("/deder/kg", first.append) and bus.connect("/deder/kg", second.append)
    assert bus.connect("/deder/rationales", got.append)
    assert bus.deliver("/deder/kg", "kg 1") == 2 and first == second == ["kg 1"] and got == []
    bus.disconnect(first.append)  # a bound method compares equal to itself
    assert bus.deliver("/deder/kg", "kg 2") == 1 and first == ["kg 1"] and second == ["kg 1", "kg 2"]
    assert bus.deliver("/deder/plan_info", "no one") == 0


def test_the_first_copy_of_a_step_claims_it() -> None:
    """The handoff and the DDS copy race; whichever comes first is served, the other dropped; only the
    handed ones are counted as handed over; the oldest tags are forgotten."""
    tags = HandedTags(keep=2)
    assert tags.claim(4, 0, True) and not tags.claim(4, 0, False)  # handed first, the DDS copy dropped
    assert tags.claim(4, 1, False) and not tags.claim(4, 1, True)  # the DDS copy first
    assert tags.claim(4, 2, True) and tags.count == 2
    assert tags.claim(4, 0, False)  # forgotten (keep=2): a tag that old is the gate's business
    assert not tags.claim(4, 2, False)
