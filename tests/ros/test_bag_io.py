"""Bags are standard rosbag2: MCAP, metadata version 9, offered QoS and message definitions recorded;
readable by a plain rosbags reader and by mcap's own reader, and regrouped into the episodes that were
written. Typed and legacy JSON bags read into the same schema objects; a bag recorded from the live
graph is read by rosbags alone (no project code), and plays back against its own recorded plans."""

import json
import random
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from deder_msgs_py.schemas import KnowledgeGraph, PayloadError, Plan, RationaleSet, encode
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_typestore

from deder_msgs_py import typed
from deder_training.ros.bag_io import (
    REFERENCE_PLAN_TOPIC,
    STRING,
    BagEpisode,
    BagError,
    bag_qos,
    decode_string,
    deder_typestore,
    encode_string,
    interface_msg_dir,
    read_bag,
    read_payloads,
    write_bag,
)
from deder_training.ros.bag_play import StepReport
from deder_training.ros.graph_client import ros_env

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
    assert (obs_qos["durability"], obs_qos["depth"]) == ("volatile", 1000)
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
    from deder_training.ros.bag_play import format_report

    bare = [StepReport(0, s, f"obs {s}", "", "GotoLocation Desk", 12.0) for s in range(3)]
    text = format_report(bare)
    assert "records no reference plans" in text and "nothing to compare" in text and "0 match" not in text
    assert text.splitlines()[1].split()[2] == "n/a"
    mixed = [StepReport(0, 0, "o", "GotoLocation Desk", "GotoLocation Desk", 1.0),
             StepReport(0, 1, "o", "PickupObject Pen Desk", "GotoLocation Bed", 1.0),
             StepReport(0, 2, "o", "", None, None)]
    assert format_report(mixed).splitlines()[-1] == "3 steps, 2 answered, 1 of 2 recorded plans matched"


# --- typed topics, legacy JSON bags, and recording the live graph -------------------------------------

T0 = 1_700_000_000_000_000_000
TAGGED = [
    KnowledgeGraph(3, 0, [("Apple", "On", "CounterTop")], "put a clean apple in fridge.", 5, 1_700_000_000.25, 1.5,
                   ["Apple", "CounterTop"], []),
    RationaleSet(3, 0, ["the goal is the fridge", "End"], "put a clean apple in fridge.", 1_700_000_000.25, 2.0,
                 {"kg": 1.5, "wait_reasoner": 0.5}, ["goal", "next_action_type"]),
    Plan(3, 0, "GotoLocation SinkBasin", ["the goal is the fridge", "End"], 1_700_000_000.25,
         {"kg": 1.5, "reasoner": 2.0, "planner": 3.0}),
    Plan(3, 1, "End", [], 1_700_000_000.5, {"planner": 1.0}),
]
TOPIC_OF = {"kg": "/deder/kg", "rationales": "/deder/rationales", "plan": "/deder/plan_info"}


def _write_tagged_bag(path: Path, payload_of, msgtype_of) -> Path:
    """A bag of one episode (task, two observations) plus the TAGGED messages, encoded by ``payload_of``."""
    store = deder_typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for topic, msgtype in [("/deder/task", STRING), ("/deder/observation", STRING)] + [
                (TOPIC_OF[k], msgtype_of(k)) for k in ("kg", "rationales", "plan")]:
            conns[topic] = writer.add_connection(topic, msgtype, typestore=store, offered_qos_profiles=[bag_qos(topic)])
        writer.write(conns["/deder/task"], T0, encode_string(TAGGED[0].task))
        writer.write(conns["/deder/observation"], T0 + 10, encode_string("You are in the middle of a room."))
        writer.write(conns["/deder/observation"], T0 + 1000, encode_string("You arrive at loc 3."))
        for i, obj in enumerate(TAGGED):
            writer.write(conns[TOPIC_OF[obj.KIND]], T0 + 20 + i, payload_of(obj))
    return path


def _legacy(obj) -> bytes:
    return encode_string(encode(obj))


def _typed(obj) -> bytes:
    from rclpy.serialization import serialize_message

    return bytes(serialize_message(typed.to_msg(obj)))


def test_the_typestore_holds_the_interfaces_from_their_msg_files() -> None:
    store = deder_typestore()
    assert (interface_msg_dir() / "PlanInfo.msg").is_file()
    for name in ("KnowledgeGraph", "RationaleSet", "PlanInfo", "Triple", "StageLatency"):
        assert f"deder_interfaces/msg/{name}" in store.types
    msgdef, _ = store.generate_msgdef("deder_interfaces/msg/PlanInfo", ros_version=2)
    assert "string plan" in msgdef and "MSG: deder_interfaces/StageLatency" in msgdef


@pytest.mark.parametrize("form", ["legacy JSON in std_msgs/String", "typed deder_interfaces"])
def test_legacy_and_typed_bags_read_into_the_same_schema_objects(tmp_path: Path, form: str) -> None:
    legacy = form.startswith("legacy")
    bag = _write_tagged_bag(tmp_path / "bag", _legacy if legacy else _typed,
                            (lambda k: STRING) if legacy else (lambda k: typed.MSG_TYPES[k]))
    payloads = read_payloads(bag)
    assert [m.value for m in payloads["/deder/kg"]] == [TAGGED[0]]
    assert [m.value for m in payloads["/deder/rationales"]] == [TAGGED[1]]
    assert [m.value for m in payloads["/deder/plan_info"]] == TAGGED[2:]
    assert [m.value for m in payloads["/deder/observation"]] == ["You are in the middle of a room.",
                                                                  "You arrive at loc 3."]
    # No /deder/reference_plan: the recorded stack's plans, matched by their (episode, step) tag.
    (episode,) = read_bag(bag)
    assert episode.task == TAGGED[0].task and episode.reference_plans == ["GotoLocation SinkBasin", "End"]


def test_a_payload_of_an_unknown_schema_version_is_refused_clearly(tmp_path: Path) -> None:
    def versioned(obj) -> bytes:
        data = json.loads(encode(obj))
        if obj is TAGGED[3]:
            data["version"] = 99
        return encode_string(json.dumps(data))

    bag = _write_tagged_bag(tmp_path / "bag", versioned, lambda k: STRING)
    with pytest.raises(PayloadError, match=r"/deder/plan_info message 1 .*unknown schema version 99 for 'plan'"):
        read_payloads(bag)
    play = _deder("bag", "play", str(bag))  # refused before any graph is looked for
    assert play.returncode == 1
    assert "Traceback" not in play.stderr and len(play.stderr.strip().splitlines()) == 1
    assert "cannot read the bag" in play.stderr and "unknown schema version 99" in play.stderr


def test_a_topic_of_an_unexpected_type_is_a_clear_bag_error(tmp_path: Path) -> None:
    bag = _write_tagged_bag(tmp_path / "bag", _typed,
                            lambda k: "deder_interfaces/msg/PlanInfo" if k == "kg" else typed.MSG_TYPES[k])
    with pytest.raises(BagError, match="/deder/kg carries deder_interfaces/msg/PlanInfo; expected "
                                       "deder_interfaces/msg/KnowledgeGraph"):
        read_payloads(bag)


# A reader that knows nothing of this project: rosbags alone, with the types it builds from the
# definitions stored in the bag (no default typestore), and any import of a deder_* module refused.
PLAIN_READER = r'''
import dataclasses, json, sys
from collections import defaultdict
from pathlib import Path

class NoProjectCode:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0].startswith("deder"):
            raise ImportError(f"project module {name} imported by the plain reader")
        return None

sys.meta_path.insert(0, NoProjectCode())
from rosbags.highlevel import AnyReader

def plain(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if not f.name.startswith("__")}
    if isinstance(obj, (list, tuple)):
        return [plain(x) for x in obj]
    return obj.tolist() if hasattr(obj, "tolist") else obj

messages = defaultdict(list)
with AnyReader([Path(sys.argv[1])]) as reader:
    connections = {c.topic: {"msgtype": c.msgtype, "format": c.msgdef.format.name, "digest": c.digest}
                   for c in reader.connections}
    for conn, timestamp, raw in reader.messages():
        messages[conn.topic].append(plain(reader.deserialize(raw, conn.msgtype)))
print(json.dumps({"connections": connections, "messages": messages,
                  "project_modules": sorted(m for m in sys.modules if m.startswith("deder"))}))
'''


def _deder(*args: str, env: dict[str, str] | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "deder_training.cli", *args], env=env, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory: pytest.TempPathFactory):
    from deder_training.ros.bag_record import expert_policy, record
    from deder_training.sim.procgen import generate_tasks

    return record(tmp_path_factory.mktemp("sim") / "bag", generate_tasks(2, seed=7), expert_policy, max_steps=4)


@pytest.fixture(scope="module")
def recorded(tiny_checkpoint: Path, sim_bag, tmp_path_factory: pytest.TempPathFactory):
    """``deder bag play SIM --checkpoint CKPT --record OUT``: the replay's JSON report and the recorded bag."""
    scratch = tmp_path_factory.mktemp("rec")
    out, report = scratch / "typed", scratch / "report.json"
    play = _deder("bag", "play", str(sim_bag[0]), "--checkpoint", str(tiny_checkpoint), "--record", str(out),
                  "--out", str(report), env=ros_env(random.randint(101, 232)))
    assert play.returncode == 0, play.stdout + play.stderr
    assert f"recorded the stack's answers to {out}" in play.stdout
    fields = [{k: v for k, v in row.items() if k != "matches"} for row in json.loads(report.read_text())]
    return [StepReport(**(row | {"rationales": tuple(row["rationales"])})) for row in fields], out


@pytest.mark.ros
@pytest.mark.slow
def test_a_recorded_graph_bag_is_read_by_plain_rosbags_with_its_own_definitions(recorded, sim_bag,
                                                                                  tmp_path: Path) -> None:
    reports, out = recorded
    _, episodes = sim_bag
    assert reports and all(r.stack_plan is not None and r.stack_episode is not None for r in reports)
    script = tmp_path / "plain_reader.py"
    script.write_text(PLAIN_READER)
    run = subprocess.run([sys.executable, "-I", str(script), str(out)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    seen = json.loads(run.stdout)
    assert seen["project_modules"] == []
    conns = seen["connections"]
    assert {t: c["msgtype"] for t, c in conns.items()} == {
        "/deder/task": STRING, "/deder/observation": STRING, "/deder/plan": STRING,
        "/deder/kg": "deder_interfaces/msg/KnowledgeGraph", "/deder/rationales": "deder_interfaces/msg/RationaleSet",
        "/deder/plan_info": "deder_interfaces/msg/PlanInfo"}
    assert all(c["format"] == "MSG" and c["digest"].startswith("RIHS01_") for c in conns.values())

    msgs = seen["messages"]
    tags = [(r.stack_episode, r.step) for r in reports]
    infos = msgs["/deder/plan_info"]
    assert [(m["episode"], m["step"], m["plan"], m["rationales"]) for m in infos] == [
        (r.stack_episode, r.step, r.stack_plan, list(r.rationales)) for r in reports]
    assert all({"kg", "reasoner", "planner"} <= {lat["stage"] for lat in m["latencies"]} for m in infos)
    rationales = msgs["/deder/rationales"]
    assert [(m["episode"], m["step"], m["rationales"]) for m in rationales] == [
        (r.stack_episode, r.step, list(r.rationales)) for r in reports]
    assert all(len(m["queries"]) == len(m["rationales"]) for m in rationales)
    kgs = msgs["/deder/kg"]
    assert [(m["episode"], m["step"]) for m in kgs] == tags
    assert [m["task"] for m in kgs] == [episodes[r.episode].task for r in reports]
    triples = [t for m in kgs for t in m["triples"]]
    assert triples and all(set(t) == {"subject", "relation", "object"} for t in triples)
    assert all(m["total_triples"] >= len(m["triples"]) and m["entities"] for m in kgs)
    # The observation's stamp travels end to end through the three typed messages of a step.
    for kg, rat, info in zip(kgs, rationales, infos, strict=True):
        assert kg["header"]["stamp"] == rat["header"]["stamp"] == info["header"]["stamp"]
    assert [m["data"] for m in msgs["/deder/plan"]] == [r.stack_plan for r in reports]
    assert [m["data"] for m in msgs["/deder/task"]] == [e.task for e in episodes]
    assert [m["data"] for m in msgs["/deder/observation"]] == [o for e in episodes for o in e.observations]

    meta = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (meta["version"], meta["storage_identifier"]) == (9, "mcap")
    qos = {t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"][0]
           for t in meta["topics_with_message_count"]}
    assert (qos["/deder/plan"]["durability"], qos["/deder/plan_info"]["depth"]) == ("transient_local", 10)


@pytest.mark.ros
@pytest.mark.slow
def test_a_recorded_graph_bag_plays_against_its_recorded_plans(recorded, sim_bag, tiny_checkpoint: Path,
                                                               tmp_path: Path) -> None:
    first, out = recorded
    _, episodes = sim_bag
    assert [(e.task, e.observations) for e in read_bag(out)] == [(e.task, e.observations) for e in episodes]
    assert [p for e in read_bag(out) for p in e.reference_plans] == [r.stack_plan for r in first]
    report = tmp_path / "again.json"
    play = _deder("bag", "play", str(out), "--checkpoint", str(tiny_checkpoint), "--out", str(report),
                  env=ros_env(random.randint(101, 232)))
    assert play.returncode == 0, play.stdout + play.stderr
    rows = json.loads(report.read_text())
    # The recorded plans come from the bag's /deder/plan_info (matched by tag); the same stack repeats them.
    assert [r["recorded_plan"] for r in rows] == [r.stack_plan for r in first]
    assert all(r["matches"] for r in rows), play.stdout
    n, k = len(rows), sum(bool(r["recorded_plan"]) for r in rows)  # an empty plan is no reference
    assert k > 0 and f"{n} steps, {n} answered, {k} of {k} recorded plans matched" in play.stdout


def test_bag_cli_usage_mistakes_are_one_line(bag: Path, tmp_path: Path) -> None:
    again = _deder("bag", "play", str(bag), "--record", str(bag))
    assert again.returncode == 2 and "never overwritten" in again.stderr and "Traceback" not in again.stderr
    stray = _deder("bag", "record", "--out", str(tmp_path / "b"), "--duration", "5")
    assert stray.returncode == 2 and "only with --live" in stray.stderr


@pytest.mark.ros
def test_the_graph_recorder_writes_send_times_not_receive_times(tmp_path: Path) -> None:
    # Messages of different publishers can reach the recorder out of the order they were sent in (kg_node's
    # task announcement after the player's first observations); read_bag splits episodes by time order, so
    # the recorder writes each message's send time. Hold the recorder's writer while two messages arrive:
    # the second waits in the queue, and with receive times it would be stamped after the hold.
    from std_msgs.msg import String

    from deder_training.ros.graph_client import PrivateNode, wait_until
    from deder_training.ros.graph_recorder import GraphRecorder, message_time

    assert message_time({"source_timestamp": 1234}) == 1234
    assert message_time({"source_timestamp": 0}) > 1234 and message_time(None) > 1234
    domain = random.randint(101, 200)
    talker = PrivateNode("deder_test_talker", domain)
    try:
        pub = talker.node.create_publisher(String, "/deder/observation", 10)
        talker.spin_in_background()
        with GraphRecorder(tmp_path / "rec", domain_id=domain) as recorder:
            recorder.wait_for_publishers(10.0, topics=["/deder/observation"])
            wait_until(lambda: pub.get_subscription_count() > 0, 10.0, "the recorder to match the talker")
            hold_s = 0.5
            with recorder._cond:
                sent = time.time_ns()
                pub.publish(String(data="first"))
                pub.publish(String(data="second"))
                time.sleep(hold_s)  # the hold itself, not a wait for discovery
                released = time.time_ns()
            assert recorder.wait_for_counts({"/deder/observation": 2}, 10.0)
    finally:
        talker.close()
    payloads = read_payloads(tmp_path / "rec")["/deder/observation"]
    assert [m.value for m in payloads] == ["first", "second"]
    assert all(sent <= m.timestamp_ns < released - hold_s / 2 * 1e9 for m in payloads), \
        [(m.timestamp_ns - sent) / 1e6 for m in payloads]
