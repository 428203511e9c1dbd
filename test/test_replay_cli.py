"""``scripts/replay.sh`` mistakes: ``replay_core.parse_remaps`` / ``parse_topics`` and the command
line's check of the request, all before rclpy starts (no ROS graph: every case fails first)."""
import subprocess
import sys

import pytest

from bag_fixtures import JOINT_TOPIC, WRENCH_TOPIC, write_demo_bag
from lfd_nodes.bag.replay_core import ReplayError, ReplayOptions, parse_remaps, parse_topics, plan_topics
from lfd_nodes.launch import ROOT


@pytest.fixture
def no_ros(monkeypatch):
    """rclpy.init fails the test: every refusal here comes before ROS starts."""
    import rclpy

    monkeypatch.setattr(rclpy, "init", lambda *a, **k: pytest.fail("rclpy.init was called"))


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("replay_cli") / "demo_000.mcap"
    write_demo_bag(path, n=20)
    return path


@pytest.mark.parametrize("items, named", [
    (["a"], "remap 'a' is not 'from:=to'"),
    ([":=b"], "':=b'"),
    (["a:="], "'a:='"),
    (["a=b"], "'a=b'"),
    (["a:=b c"], "'b c' is not a valid topic name"),      # rclpy InvalidTopicNameException after start
    (["a:=b:=c"], "'b:=c' is not a valid topic name"),
    (["a:=1b"], "'1b' is not a valid topic name"),
    (["a:=b//c"], "'b//c'"),
    (["a:=b/"], "'b/'"),
    (["a:=b", "a:=c"], "already remapped to /b"),          # the last one silently won
])
def test_parse_remaps_names_the_bad_item(items, named):
    with pytest.raises(ReplayError) as e:
        parse_remaps(items)
    assert named in str(e.value)


def test_parse_remaps_and_topics_accept_good_names():
    assert parse_remaps(["a:=/b/c", "/x:=y_1"]) == {"/a": "/b/c", "/x": "/y_1"}
    assert parse_remaps("a:=b,c:=d") == {"/a": "/b", "/c": "/d"}
    assert parse_topics(" a, /b ,") == ["/a", "/b"] and parse_topics("") == []


@pytest.mark.parametrize("text", ["a b", "a,b c", "/1a", "a//b", "a:=b"])
def test_parse_topics_names_an_invalid_name(text):
    with pytest.raises(ReplayError, match="not a valid topic name"):
        parse_topics(text)


def test_a_remap_of_a_topic_not_played_is_refused(bag):
    from lfd_nodes.bag.reader import open_bag

    topics = open_bag(bag).topics
    with pytest.raises(ReplayError, match=r"cannot remap \['/nope'\]: not in the bag"):
        plan_topics(topics, ReplayOptions(remap={"/nope": "/x"}), path=str(bag))
    with pytest.raises(ReplayError, match=r"cannot remap \['/rig/joint_states'\]: not played"):
        plan_topics(topics, ReplayOptions(topics=(WRENCH_TOPIC,), remap={JOINT_TOPIC: "/x"}), path=str(bag))
    assert [p.published for p in plan_topics(topics, ReplayOptions(remap={JOINT_TOPIC: "/x"}))] == \
        [WRENCH_TOPIC, "/x"]


@pytest.mark.parametrize("args, named", [
    (["--rate", "0"], "rate must be a finite number > 0, got 0.0"),
    (["--rate", "nan"], "got nan"),
    (["--start", "-1"], "start must be a finite number of seconds >= 0"),
    (["--topics", "nosuch"], "has no topic ['/nosuch']"),
    (["--topics", "a b"], "'a b' is not a valid topic name"),
    (["--remap", "a"], "remap 'a' is not 'from:=to'"),
    (["--remap", "rig/joint_states:=js:=x"], "'js:=x' is not a valid topic name"),
    (["--remap", "nosuch:=b"], "cannot remap ['/nosuch']"),
])
def test_the_command_line_refuses_before_ros_starts(bag, args, named, capsys, no_ros):
    """In-process: main exits 1 with one ``replay:`` line and rclpy was never initialised."""
    from lfd_nodes.nodes import replay

    with pytest.raises(SystemExit) as e:
        replay.main(["replay", str(bag), *args])
    assert e.value.code == 1
    err = capsys.readouterr().err
    assert named in err and err.startswith("replay: ") and len(err.strip().splitlines()) == 1, err


@pytest.mark.parametrize("path, named", [
    ("missing.mcap", "does not exist"), ("empty_dir", "holds no .mcap bag"), ("not_a_bag.mcap", "not an MCAP file"),
])
def test_a_bad_path_is_named(tmp_path, path, named, capsys, no_ros):
    from lfd_nodes.nodes import replay

    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "not_a_bag.mcap").write_text("hello\n")
    with pytest.raises(SystemExit):
        replay.main(["replay", str(tmp_path / path)])
    assert named in capsys.readouterr().err


def test_script_without_arguments_and_negative_wait(bag):
    script = str(ROOT / "scripts" / "replay.sh")
    r = subprocess.run([script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "usage:" in r.stderr, (r.returncode, r.stderr)
    r = subprocess.run([sys.executable, "-m", "lfd_nodes.nodes.replay", str(bag), "--wait-for-subscribers", "-1"],
                       capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2 and "--wait-for-subscribers: must be a whole number >= 0, got -1" in r.stderr, r.stderr
