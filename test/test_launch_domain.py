"""A ROS_DOMAIN_ID that is not a domain id stops every entry point with one line naming it, before
any node starts (no ROS graph in these tests: each one fails before starting anything).

rcl reads the variable with ``strtoul(..., 0)``: ``abc`` stopped each node with an RCLError
traceback after the launch had printed "started", ``-1`` silently ran in the default domain 0,
``010`` in domain 8 (octal) and ``12abc`` in 12, while the jobs' own ``int()`` raised a ValueError
traceback on ``abc`` and read ``010`` as 10; 300 started the nodes and let Fast DDS fail."""
import os
import subprocess
import sys

import pytest

from lfd_nodes.launch import ROOT, Graph, LaunchError

BAD = ["abc", "-1", "300", "010", "0x10", " 7", "12abc", "233"]


@pytest.mark.parametrize("value", BAD)
def test_bad_values_are_refused_by_name(value):
    from lfd_nodes.launch import check_domain_id

    with pytest.raises(LaunchError) as e:
        check_domain_id(value)
    assert repr(value) in str(e.value) or value.strip() in str(e.value)
    assert "ROS_DOMAIN_ID" in str(e.value)


def test_good_values_and_unset():
    from lfd_nodes.launch import check_domain_id, domain_id_from_env

    assert [check_domain_id(v) for v in ("0", "61", "232")] == [0, 61, 232]
    assert check_domain_id(61) == 61
    assert domain_id_from_env({}) is None and domain_id_from_env({"ROS_DOMAIN_ID": ""}) is None
    assert "octal" in pytest.raises(LaunchError, check_domain_id, "010").value.args[0]


def test_graph_refuses_a_bad_environment_before_starting(tmp_path):
    with pytest.raises(LaunchError, match="'abc'"):
        Graph("arm", env={"ROS_DOMAIN_ID": "abc", "PATH": os.environ["PATH"]}, log_dir=tmp_path)
    with pytest.raises(LaunchError, match="300"):
        Graph("arm", domain_id=300)


def test_jobs_domain_refuses_instead_of_a_traceback():
    from lfd_nodes.jobs.record import ensure_domain_id

    with pytest.raises(LaunchError, match="'abc'"):
        ensure_domain_id({"ROS_DOMAIN_ID": "abc"})
    with pytest.raises(LaunchError, match="'010'"):
        ensure_domain_id({"ROS_DOMAIN_ID": "010"})
    assert ensure_domain_id({"ROS_DOMAIN_ID": "61"}) == 61


@pytest.fixture
def no_graph(monkeypatch):
    """Any attempt to start a node fails the test (so that a regression cannot leave a sim running
    in the domain rcl made of the bad value: 0 for -1, 8 for 010)."""
    def refuse(*a, **k):
        pytest.fail("a node was started")
    monkeypatch.setattr(Graph, "start", refuse)


@pytest.mark.parametrize("value", ["abc", "-1", "300", "010"])
def test_rig_refuses_before_starting_a_node(value, monkeypatch, no_graph, capsys):
    from lfd_nodes.jobs import rig

    monkeypatch.setenv("ROS_DOMAIN_ID", value)
    assert rig.main(["arm", "--nodes", "sim"]) == 2
    out, err = capsys.readouterr()
    assert "started" not in out and err.startswith("rig: ") and value in err, (out, err)


@pytest.mark.parametrize("value", ["abc", "-1", "300"])
def test_record_refuses_before_starting_a_node(tmp_path, value, monkeypatch, no_graph, capsys):
    from lfd_nodes.jobs import record

    monkeypatch.setenv("ROS_DOMAIN_ID", value)
    assert record.main(["--rig", "arm", "--out", str(tmp_path / "ds"), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("record: ") and value in err, err
    assert not (tmp_path / "ds").exists()


def test_lfd_jobs_refuse_before_calibrating(tmp_path, monkeypatch, capsys):
    """lfd.sh ball_in_box / pouring / table_assembly: the domain is checked first (the calibration,
    when missing, takes half a minute before the first graph)."""
    from lfd_nodes.jobs import ball_in_box, pouring, table_assembly

    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    monkeypatch.setattr(ball_in_box, "ensure_calibration", lambda *a, **k: pytest.fail("calibrated"))
    assert ball_in_box.main(["--out-root", str(tmp_path), "--name", "x"]) != 0
    assert pouring.main(["--out-root", str(tmp_path), "--name", "x"]) != 0
    assert table_assembly.main(["--name", "x", "--results", str(tmp_path / "r")]) != 0
    err = capsys.readouterr().err
    assert err.count("ROS_DOMAIN_ID='abc'") == 3, err
    assert not (tmp_path / "x").exists()


def test_replay_refuses_before_ros_starts(tmp_path):
    r = subprocess.run([sys.executable, "-m", "lfd_nodes.nodes.replay", str(tmp_path / "nope.mcap")],
                       capture_output=True, text=True, timeout=60, cwd=ROOT, env=dict(os.environ, ROS_DOMAIN_ID="abc"))
    assert r.returncode == 1 and "ROS_DOMAIN_ID='abc'" in r.stderr and "Traceback" not in r.stderr, r.stderr
