"""Bags are standard rosbag2: MCAP, metadata version 9, std_msgs/String, offered QoS recorded; readable by
a plain rosbags reader and by mcap's own reader, and regrouped into the episodes that were written."""

from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import WriterError
from rosbags.typesys import Stores, get_typestore

from deder_training.ros.bag_io import (
    REFERENCE_PLAN_TOPIC,
    BagEpisode,
    decode_string,
    read_bag,
    write_bag,
)

EPISODES = [
    BagEpisode("put a clean apple in fridge.", ["You are in the middle of a room.", "You arrive at loc 3."],
               ["GotoLocation SinkBasin", "End"], "t0", True),
    BagEpisode("look at alarmclock under the desklamp.", ["You are in the middle of a room. ünïcode"],
               ["GotoLocation Desk"], "t1", False),
]


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    return write_bag(tmp_path / "bag", EPISODES, period_s=0.2)


def test_metadata_is_version_9_mcap_with_qos(bag: Path) -> None:
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert set(topics) == {"/deder/task", "/deder/observation", REFERENCE_PLAN_TOPIC}
    assert topics["/deder/observation"]["message_count"] == 3
    task_qos = topics["/deder/task"]["topic_metadata"]["offered_qos_profiles"][0]
    assert (task_qos["reliability"], task_qos["durability"], task_qos["depth"]) == ("reliable", "transient_local", 1)
    obs_qos = topics["/deder/observation"]["topic_metadata"]["offered_qos_profiles"][0]
    assert (obs_qos["durability"], obs_qos["depth"]) == ("volatile", 10)
    assert all(t["topic_metadata"]["type"] == "std_msgs/msg/String" for t in topics.values())


def test_roundtrip_through_our_reader(bag: Path) -> None:
    assert read_bag(bag) == EPISODES


def test_plain_rosbags_anyreader_reads_it(bag: Path) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([bag], default_typestore=store) as reader:
        texts = [(c.topic, reader.deserialize(raw, c.msgtype).data) for c, _, raw in reader.messages()]
    assert texts[0] == ("/deder/task", EPISODES[0].task)
    assert ("/deder/observation", EPISODES[1].observations[0]) in texts
    assert len(texts) == 2 + 3 + 3


def test_mcap_own_reader_reads_it(bag: Path) -> None:
    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as handle:
        rows = [(ch.topic, sch.name, ch.message_encoding, decode_string(m.data), m.log_time)
                for sch, ch, m in make_reader(handle).iter_messages()]
    assert {r[1] for r in rows} == {"std_msgs/msg/String"}
    assert {r[2] for r in rows} == {"cdr"}
    times = [r[4] for r in rows]
    assert times == sorted(times)
    observations = [r[3] for r in rows if r[0] == "/deder/observation"]
    assert observations == EPISODES[0].observations + EPISODES[1].observations


def test_existing_bag_is_never_overwritten(bag: Path) -> None:
    with pytest.raises(WriterError):
        write_bag(bag, EPISODES)


def test_bad_period_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="period_s"):
        write_bag(tmp_path / "b", EPISODES, period_s=0)


def test_the_play_report_says_when_a_bag_has_no_reference_plans() -> None:
    from deder_training.ros.bag_play import StepReport, format_report

    bare = [StepReport(0, s, f"obs {s}", "", "GotoLocation Desk", 12.0) for s in range(3)]
    text = format_report(bare)
    assert "records no reference plans" in text and "nothing to compare" in text and "0 match" not in text
    assert text.splitlines()[1].split()[2] == "n/a"
    mixed = [StepReport(0, 0, "o", "GotoLocation Desk", "GotoLocation Desk", 1.0),
             StepReport(0, 1, "o", "PickupObject Pen Desk", "GotoLocation Bed", 1.0),
             StepReport(0, 2, "o", "", None, None)]
    assert format_report(mixed).splitlines()[-1] == "3 steps, 2 answered, 1 of 2 recorded plans matched"
