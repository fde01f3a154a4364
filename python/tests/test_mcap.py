"""`skein run --mcap` and `skein export`, read back by independent readers: the
`mcap` package with `mcap-ros2-support` (every message decoded against its
schema) and `rosbags` (the file opened as a ROS 2 bag, the standard types checked
against its ROS 2 Jazzy type store)."""

import collections
import csv
import json
import subprocess
from pathlib import Path

import pytest

from conftest import ROOT, need

mcap_reader = need("mcap.reader")
mcap_ros2 = need("mcap_ros2.decoder")
rosbag2 = need("rosbags.rosbag2")
typesys = need("rosbags.typesys")

EPOCH_NS = 1_704_067_200 * 1_000_000_000
PER_UAV = ("pose", "odom", "reference", "cmd", "cmd_attitude", "rotors")


def run_with_mcap(skein_cli, scenario, out):
    subprocess.run(
        [skein_cli, "run", str(ROOT / "scenarios" / scenario), "--out", str(out), "--quiet", "--mcap"],
        check=True,
    )
    return out / "run.mcap"


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def decode_all(path):
    """Every message, decoded by mcap-ros2-support: {topic: [(log_time, msg)]}."""
    out = collections.defaultdict(list)
    with open(path, "rb") as f:
        reader = mcap_reader.make_reader(f, decoder_factories=[mcap_ros2.DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            out[channel.topic].append((message.log_time, decoded))
        summary = reader.get_summary()
        meta = {m.name: m for m in reader.iter_metadata()}
        attachments = list(reader.iter_attachments())
    return out, summary, meta, attachments


@pytest.fixture(scope="module")
def field_run(tmp_path_factory, skein_cli):
    out = tmp_path_factory.mktemp("mcap") / "pair-field-paper"
    return out, run_with_mcap(skein_cli, "pair-field-paper.toml", out)


def test_every_message_decodes_and_counts_match_the_csv(field_run):
    out, path = field_run
    topics, summary, meta, attachments = decode_all(path)
    rows = read_csv(out / "trajectory.csv")
    events = read_csv(out / "events.csv")
    per_uav = collections.Counter(r["uav"] for r in rows)
    for uav, n in per_uav.items():
        for t in PER_UAV:
            assert len(topics[f"/uav{uav}/{t}"]) == n, (uav, t)
    assert len(topics["/tf"]) == len(rows)
    assert len(topics["/formation/error"]) == len({r["t_s"] for r in rows})
    assert len(topics["/formation/events"]) == len(events)
    assert len(topics["/obstacles"]) == 1
    assert len(topics["/summary"]) == 1
    assert json.loads(topics["/summary"][0][1].data) == json.loads((out / "summary.json").read_text())
    # Eight columns of the paper's field, each with its influence range.
    markers = topics["/obstacles"][0][1].markers
    assert len(markers) == 16 and {m.ns for m in markers} == {"obstacles", "influence"}
    assert all(m.type == 3 for m in markers)  # CYLINDER


def test_positions_times_and_events_equal_the_csv(field_run):
    out, path = field_run
    topics, *_ = decode_all(path)
    rows = read_csv(out / "trajectory.csv")
    by_uav = collections.defaultdict(list)
    for r in rows:
        by_uav[r["uav"]].append(r)
    for uav, rs in by_uav.items():
        poses = topics[f"/uav{uav}/pose"]
        for r, (log_time, msg) in zip(rs, poses):
            p = msg.pose.position
            assert abs(p.x - float(r["x_m"])) <= 1e-9
            assert abs(p.y - float(r["y_m"])) <= 1e-9
            assert abs(p.z - float(r["z_m"])) <= 1e-9
            assert log_time == EPOCH_NS + round(float(r["t_s"]) * 1e9)
            assert msg.header.frame_id == "world"
        odom = topics[f"/uav{uav}/odom"]
        assert odom[0][1].child_frame_id == f"uav{uav}"
        rotors = topics[f"/uav{uav}/rotors"][-1][1]
        assert list(rotors.data) == [float(rs[-1][f"rotor{k}_radps"]) for k in range(1, 5)]
        ref = topics[f"/uav{uav}/reference"][-1][1].pose.position
        assert abs(ref.x - float(rs[-1]["ref_x_m"])) <= 1e-9
    events = read_csv(out / "events.csv")
    for e, (_, msg) in zip(events, topics["/formation/events"]):
        assert msg.sender == int(e["sender"]) and msg.kind == e["kind"]
        assert list(msg.receivers) == [int(x) for x in e["receivers"].split(";") if x]


def test_metadata_and_attachment_carry_the_scenario(field_run):
    out, path = field_run
    _, summary, meta, attachments = decode_all(path)
    text = (out / "scenario.toml").read_text()
    m = meta["skein"].metadata
    assert m["scenario_toml"] == text
    assert m["seed"] == str(json.loads((out / "summary.json").read_text())["seed"])
    assert m["skein_version"]
    assert [a.name for a in attachments] == ["scenario.toml"]
    assert attachments[0].data.decode() == text


def test_rosbags_opens_it_as_a_ros2_bag_with_the_standard_definitions(field_run):
    _, path = field_run
    jazzy = typesys.get_typestore(typesys.Stores.ROS2_JAZZY)
    store = typesys.get_typestore(typesys.Stores.EMPTY)
    with rosbag2.Reader(path) as bag:
        assert bag.message_count > 20_000
        for c in bag.connections:
            defined = typesys.get_types_from_msg(c.msgdef.data, c.msgtype)
            for name, fields in defined.items():
                if not name.startswith("skein_msgs/"):
                    # The same fields and constants as ROS 2 Jazzy's own.
                    assert fields == jazzy.fielddefs[name], name
            store.register(defined)
        n = 0
        for conn, t, raw in bag.messages():
            store.deserialize_cdr(raw, conn.msgtype)
            n += 1
        assert n == bag.message_count


def test_export_of_the_run_directory_writes_the_same_bytes(field_run, skein_cli, tmp_path):
    out, path = field_run
    subprocess.run([skein_cli, "export", str(out), "--mcap", str(tmp_path / "again.mcap")], check=True,
                   capture_output=True)
    assert (tmp_path / "again.mcap").read_bytes() == path.read_bytes()


def test_attack_windows_are_logged(skein_cli, tmp_path):
    path = run_with_mcap(skein_cli, "pair-dos-50.toml", tmp_path / "dos")
    topics, *_ = decode_all(path)
    windows = topics["/attacks"]
    assert windows, "pair-dos-50 has attack windows"
    start, msg = windows[0]
    assert msg.start.sec * 10**9 + msg.start.nanosec == start
    assert (msg.end.sec, msg.end.nanosec) > (msg.start.sec, msg.start.nanosec)


def test_the_100_s_pair_hover_at_50_hz_is_under_10_mb(skein_cli, tmp_path):
    path = run_with_mcap(skein_cli, "pair-hover-self.toml", tmp_path / "hover")
    assert path.stat().st_size < 10_000_000


def test_export_of_a_launch_takes_each_uav_from_its_own_agents_log(skein_cli, tmp_path):
    out = tmp_path / "launch"
    subprocess.run(
        [skein_cli, "launch", str(ROOT / "scenarios/pair-hover-self.toml"), "--out", str(out),
         "--quiet", "--duration", "4", "--settle", "2"],
        check=True,
    )
    # Make the merged file useless: the export must not read it.
    (out / "trajectory.csv").write_text("broken\n")
    subprocess.run([skein_cli, "export", str(out), "--mcap"], check=True, capture_output=True)
    topics, *_ = decode_all(out / "run.mcap")
    for uav in (1, 2):
        own = [r for r in read_csv(out / "agents" / f"uav-{uav}" / "trajectory.csv") if r["uav"] == str(uav)]
        poses = topics[f"/uav{uav}/pose"]
        assert len(poses) == len(own) > 100
        for r, (log_time, msg) in zip(own, poses):
            assert msg.pose.position.x == float(r["x_m"])
            assert log_time == EPOCH_NS + round(float(r["t_s"]) * 1e9)
        sent = [e for e in read_csv(out / "agents" / f"uav-{uav}" / "events.csv") if e["sender"] == str(uav)]
        assert sum(1 for _, m in topics["/formation/events"] if m.sender == uav) == len(sent)
    assert len(topics["/tf"]) == sum(len(topics[f"/uav{u}/pose"]) for u in (1, 2))


def test_export_of_a_directory_of_runs_writes_one_file_per_run(skein_cli, tmp_path):
    for name in ("hover-yaw.toml", "single-waypoints.toml"):
        subprocess.run([skein_cli, "run", str(ROOT / "scenarios" / name), "--out",
                        str(tmp_path / "runs" / name[:-5]), "--quiet"], check=True)
    done = subprocess.run([skein_cli, "export", str(tmp_path / "runs"), "--mcap"], check=True,
                          capture_output=True, text=True).stdout
    assert done.count("wrote") == 2
    for name in ("hover-yaw", "single-waypoints"):
        topics, *_ = decode_all(tmp_path / "runs" / name / "run.mcap")
        assert len(topics["/uav1/pose"]) > 100


def test_export_errors_name_the_directory(skein_cli, tmp_path):
    r = subprocess.run([skein_cli, "export", str(tmp_path), "--mcap"], capture_output=True, text=True)
    assert r.returncode != 0 and str(tmp_path) in r.stderr and "no run directory" in r.stderr


def test_the_foxglove_layout_names_only_topics_a_pair_run_has(field_run):
    _, path = field_run
    topics, *_ = decode_all(path)
    layout = json.loads((ROOT / "docs/foxglove/skein-pair-layout.json").read_text())
    named = set(layout["configById"]["3D!skein"]["topics"])
    for panel in layout["configById"].values():
        for p in panel.get("paths", []):
            named.add(p["value"].split(".")[0])
        if "topicPath" in panel:
            named.add(panel["topicPath"].split(".")[0])
    assert named <= set(topics), named - set(topics)
