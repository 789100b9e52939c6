"""ALFWorld display names and the SceneCatalog read from the installed alfworld wheel."""

from __future__ import annotations

import pytest

from deder_training.sim.naming import TypeNames, demangle_pddl_id, display_names, display_type, mangle_alfred_id
from deder_training.sim.scenes import SceneCatalog, default_catalog, location_id


def test_first_sorted_id_gets_the_highest_number():
    ids = ["Drawer_bar__plus_01_dot_00", "Drawer_bar__minus_02_dot_00", "Drawer_bar__minus_01_dot_00", "Desk_bar_x"]
    names = display_names(ids)
    # Sorted ascending: _minus_01 < _minus_02 < _plus_01 -> drawer 3, drawer 2, drawer 1.
    assert names["Drawer_bar__minus_01_dot_00"] == "drawer 3"
    assert names["Drawer_bar__minus_02_dot_00"] == "drawer 2"
    assert names["Drawer_bar__plus_01_dot_00"] == "drawer 1"
    assert names["Desk_bar_x"] == "desk 1"


def test_basin_ids_and_ids_without_bar():
    sink = "Sink_bar__minus_01_dot_90_bar__plus_00_dot_97_bar__minus_01_dot_50_bar_SinkBasin"
    assert display_type(sink) == "sinkbasin"
    assert display_type("Sink_bar__minus_01_dot_90") == "sink"
    names = display_names([sink, "Sink_bar__minus_01_dot_90", "agent1", "Apple_2", "Apple_10"])
    assert names[sink] == "sinkbasin 1" and names["Sink_bar__minus_01_dot_90"] == "sink 1"
    assert names["agent1"] == "agent1"
    assert sorted([names["Apple_2"], names["Apple_10"]]) == ["apple 1", "apple 2"]
    assert display_names(["loc_bar_1_bar_2", "loc_bar__minus_1_bar_2"]) == {
        "loc_bar__minus_1_bar_2": "loc 1", "loc_bar_1_bar_2": "loc 2"}  # "1" sorts before "_"


def test_mangling_round_trips():
    alfred = "Apple|-01.20|+00.71|+03.76"
    assert mangle_alfred_id(alfred) == "Apple_bar__minus_01_dot_20_bar__plus_00_dot_71_bar__plus_03_dot_76"
    assert demangle_pddl_id(mangle_alfred_id(alfred)) == alfred


def test_type_names_resolve_case_insensitively():
    types = TypeNames(["SinkBasin", "Sink", "CounterTop", "DeskLamp"])
    assert types.resolve("sinkbasin") == types.resolve("SinkBasin") == types.resolve("Sink") == "SinkBasin"
    assert types.resolve("countertop") == "CounterTop" and types.resolve("desk lamp") == "DeskLamp"
    assert types.resolve("Unicorn") is None and "Unicorn" not in types


def test_catalog_reads_the_wheel():
    cat = default_catalog()
    assert len(cat.scenes) == 120 and cat.scenes[0] == "FloorPlan1" and cat.scenes[-1] == "FloorPlan430"
    scene = cat.scene("FloorPlan1")
    assert scene.room_type == "Kitchen" and "Apple" in scene.object_types
    sinks = [r for r in scene.receptacles if r.object_type == "SinkBasin"]
    assert sinks and sinks[0].object_id.endswith("|SinkBasin") and sinks[0].pddl_id.endswith("_bar_SinkBasin")
    assert cat.scene("FloorPlan301").room_type == "Bedroom"
    assert cat.can_contain("Fridge", "Apple") and not cat.can_contain("Fridge", "DeskLamp")
    assert cat.can_contain("DiningTable", "Apple")  # the constants file copies TableTop onto tables
    assert "SideTable" in cat.compatible_receptacles("KeyChain")
    assert cat.is_openable("Fridge") and not cat.is_openable("CounterTop")
    assert {"Apple", "Mug"} <= cat.heatable and "DeskLamp" in cat.toggleable and "Bowl" in cat.movable_receptacles
    assert cat.domain_rules == {"HeatObject": {"Microwave"}, "CoolObject": {"Fridge"},
                                "CleanObject": {"SinkBasin"}, "SliceObject": {"Knife", "ButterKnife"}}
    with pytest.raises(KeyError, match="unknown scene"):
        cat.scene("FloorPlan999")


def test_location_ids_match_alfworld_spelling():
    assert location_id((0.0, -1.0, 180, 45)) == "loc_bar_0_bar__minus_4_bar_2_bar_45"
    assert location_id((1.25, 0.5, 270, -30)) == "loc_bar_5_bar_2_bar_3_bar__minus_30"


def test_catalog_on_a_missing_wheel_fails_clearly(tmp_path):
    with pytest.raises(Exception, match="constants"):
        SceneCatalog(root=tmp_path)
