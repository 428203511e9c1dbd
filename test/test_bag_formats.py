"""Schema texts, offered_qos_profiles YAML and the lfd_demo metadata record."""

import json
import re
import subprocess
from pathlib import Path

import pytest
from mcap_ros2._dynamic import generate_dynamic

from lfd_nodes.bag import (
    BagSchemaError,
    BagUsageError,
    DemoMetadata,
    MetadataError,
    config_hash,
    git_sha,
    offered_qos_yaml,
    parse_offered_qos,
    qos_profile,
)
from lfd_nodes.bag import schemas
from lfd_nodes.bag.qos import DURATION_INFINITE


@pytest.mark.parametrize("msg_type", schemas.LOGGED_TYPES)
def test_committed_schema_equals_text_regenerated_from_installed_msg_files(msg_type, tmp_path):
    (path,) = schemas.write_schema_files(tmp_path, types=[msg_type])
    assert schemas.schema_text(msg_type) == path.read_text(encoding="utf-8")


@pytest.mark.parametrize("msg_type", schemas.LOGGED_TYPES)
def test_schema_parses_in_mcap_ros2_and_rosbags(msg_type):
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.msg import get_types_from_msg

    text = schemas.schema_text(msg_type)
    assert msg_type in generate_dynamic(msg_type, text)
    types = get_types_from_msg(text, msg_type)
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    assert msg_type in types
    # The field list rosbags reads from our text is the one of its Jazzy store.
    assert [f[0] for f in types[msg_type][1]] == [f[0] for f in jazzy.fielddefs[msg_type][1]]


def test_wrench_schema_layout_is_rosbag2s():
    text = schemas.schema_text("geometry_msgs/WrenchStamped")
    separators = [line for line in text.split("\n") if line.startswith("MSG: ")]
    # rosbag2 lists dependencies depth first, sorted, each once, without the /msg/ part.
    assert separators == ["MSG: geometry_msgs/Wrench", "MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert "\n\n" + "=" * 80 + "\nMSG: geometry_msgs/Wrench\n" in text
    assert text.count("MSG: geometry_msgs/Vector3") == 1


def test_type_hashes_match_installed_type_descriptions():
    for msg_type in schemas.LOGGED_TYPES:
        assert schemas.type_hash(msg_type) == schemas.installed_type_hash(msg_type)


def test_unknown_type_and_bad_name_raise_schema_errors():
    with pytest.raises(BagSchemaError, match="not of the form"):
        schemas.normalize_type("WrenchStamped")
    with pytest.raises(BagSchemaError, match="nav_msgs__Odometry.msg"):
        schemas.schema_text("nav_msgs/msg/Odometry")


def test_offered_qos_yaml_is_rosbag2_text_and_parses_back():
    profiles = [qos_profile(depth=200), qos_profile(depth=1, durability="transient_local", deadline=DURATION_INFINITE)]
    text = offered_qos_yaml(profiles)
    assert text.startswith("- history: keep_last\n  depth: 200\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 0\n    nsec: 0\n")
    assert "\n- history: keep_last\n  depth: 1\n" in text
    assert "    sec: 9223372036\n    nsec: 854775807" in text
    assert not text.endswith("\n")
    assert parse_offered_qos(text) == profiles
    assert offered_qos_yaml([]) == "[]" and parse_offered_qos("[]") == []


def test_parse_offered_qos_reads_humble_integer_enums():
    text = offered_qos_yaml([qos_profile()]).replace("reliability: reliable", "reliability: 2").replace("history: keep_last", "history: 1")
    (profile,) = parse_offered_qos(text)
    assert profile["reliability"] == "best_effort" and profile["history"] == "keep_last"


@pytest.mark.parametrize("bad", ["- history: keep_most", "{a: 1}", "- [", "- history: keep_last\n  depth: 3"])
def test_parse_offered_qos_rejects_bad_text(bad):
    with pytest.raises(BagUsageError, match="offered_qos_profiles"):
        parse_offered_qos(bad)


def _demo():
    return DemoMetadata(
        rig="pouring", index=4, split="query", initial_condition={"fill": 0.8, "q0": [0.0, -1.2]},
        task_parameter=[0.1, 0.2], operator_profile="careful", seed=11, command_delay_ticks=2,
        outcome="success", message_counts={"/a": 10}, losses={"/a": 1}, software_version="abc",
        config_hash="f" * 64, start_ns=5_000_000_000, end_ns=9_000_000_000, extra={"note": "x"},
    )


def test_demo_metadata_round_trip_is_all_strings():
    record = _demo().to_record()
    assert record["schema_version"] == "1"
    assert all(isinstance(v, str) for v in record.values())
    assert json.loads(record["initial_condition"]) == {"fill": 0.8, "q0": [0.0, -1.2]}
    assert DemoMetadata.from_record(record) == _demo()


def test_demo_metadata_refuses_newer_version_and_bad_values():
    record = _demo().to_record()
    with pytest.raises(MetadataError, match="newer"):
        DemoMetadata.from_record({**record, "schema_version": "2"}, source="demo.mcap")
    with pytest.raises(MetadataError, match="no schema_version"):
        DemoMetadata.from_record({k: v for k, v in record.items() if k != "schema_version"})
    with pytest.raises(MetadataError, match="seed"):
        DemoMetadata.from_record({**record, "seed": "{oops"})
    with pytest.raises(MetadataError, match="split"):
        DemoMetadata(rig="pouring", index=0, split="validation")
    with pytest.raises(MetadataError, match="JSON"):
        DemoMetadata(rig="pouring", index=0, split="train", task_parameter=float("nan")).to_record()


def test_git_sha_and_config_hash(tmp_path):
    assert git_sha(tmp_path) == "unknown"
    # the suite runs in a git checkout (README): HEAD itself, not "unknown"
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True,
                          check=True).stdout.strip()
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", git_sha()) and git_sha().split("+")[0] == head
    assert config_hash({"b": 1, "a": [1, 2]}) == config_hash({"a": [1, 2], "b": 1})
    assert config_hash({"a": 1}) != config_hash({"a": 2})
