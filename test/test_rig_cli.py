"""``scripts/rig.sh`` (``lfd_nodes.jobs.rig``): every mistake on its command line is one
``rig: ...`` line (or argparse's error) and exit 2, before any node starts. No ROS graph here:
each case fails before :class:`lfd_nodes.launch.Graph` starts a process."""
from pathlib import Path

import pytest
import yaml

from lfd_nodes.jobs import rig
from lfd_nodes.jobs.rig import parse_sets
from lfd_nodes.launch import CONFIG_DIR, NODES, LaunchError


def declared_parameters(node):
    from lfd_nodes.launch import declared_parameters

    return declared_parameters(node)


@pytest.fixture
def no_graph(monkeypatch):
    """Any attempt to start a node fails the test."""
    def refuse(*a, **k):
        pytest.fail("a node was started")
    monkeypatch.setattr(rig.Graph, "start", refuse)


@pytest.mark.parametrize("item, named", [
    ("sim.x=[1,", "'sim.x=[1,'"),                  # not YAML: was a yaml ParserError traceback
    ("sim.rig_params={bottle: 1.5l", "rig_params"),
    ("sim.x=@foo", "@foo"),
])
def test_a_value_that_is_not_yaml_is_named(item, named):
    with pytest.raises(LaunchError, match="not valid YAML") as e:
        parse_sets([item])
    assert named in str(e.value)


@pytest.mark.parametrize("item, named", [
    ("sim.bottle=1.5l", "'bottle'"),               # rclpy ignores an undeclared override
    ("haptic.profil=quick", "'profil'"),
    ("recorder.topic=[a]", "'topic'"),
])
def test_an_unknown_parameter_is_named_with_the_nodes_parameters(item, named):
    with pytest.raises(LaunchError) as e:
        parse_sets([item])
    msg = str(e.value)
    assert named in msg and "has no parameter" in msg
    node = item.split(".")[0]
    assert all(p in msg for p in declared_parameters(node) if p != "use_sim_time"), msg


@pytest.mark.parametrize("item, named", [
    ("sim.episodes=abc", "integer"),               # node traceback: InvalidParameterTypeException
    ("sim.episodes=2.5", "integer"),
    ("sim.wait_for_commands=1", "boolean"),
    ("sim.pacing=", "no value"),                   # was the string 'None' for the sim
    ("sim.=x", "node.param=value"),
    ("sims.pacing=lockstep", "node.param=value"),
    ("sim", "node.param=value"),
])
def test_a_wrong_value_or_form_is_named(item, named):
    with pytest.raises(LaunchError, match=named):
        parse_sets([item])


def test_values_converted_to_what_the_node_declares():
    sets = parse_sets(["sim.episode_duration_s=5", 'sim.rig_params={"bottle": "1.5l"}',
                       "sim.lockstep_inputs=[joint_command]", "recorder.output_dir=2024", "sim.pacing=lockstep"])
    assert sets["sim"]["episode_duration_s"] == 5.0 and isinstance(sets["sim"]["episode_duration_s"], float)
    assert sets["sim"]["rig_params"] == '{"bottle": "1.5l"}'
    assert sets["sim"]["lockstep_inputs"] == '["joint_command"]'
    assert sets["recorder"]["output_dir"] == "2024"
    assert sets["sim"]["pacing"] == "lockstep"


def test_every_configured_parameter_is_declared():
    """declared_parameters reads the nodes' sources; the rigs' parameter files name only those."""
    for cfg in sorted(Path(CONFIG_DIR).glob("*.yaml")):
        for node, body in (yaml.safe_load(cfg.read_text()) or {}).items():
            declared = declared_parameters(node)
            for key in (body or {}).get("ros__parameters", {}):
                assert key in declared, f"{cfg.name}: {node}.{key} is not declared by the node"
    for node in NODES:
        assert len(declared_parameters(node)) > 3, node


@pytest.mark.parametrize("text, named", [
    ("sim,bogus", "['bogus']"), ("", "names no node"), (",,", "names no node"), ("sim,sim", "more than once")])
def test_nodes_are_checked_before_any_starts(text, named):
    from lfd_nodes.jobs.rig import parse_nodes

    with pytest.raises(LaunchError) as e:
        parse_nodes(text, "arm")
    assert named in str(e.value)


@pytest.mark.parametrize("argv, named", [
    (["arm", "--nodes", "sim,bogus"], "unknown node(s) ['bogus']"),    # sim used to start first
    (["arm", "--nodes", "sim", "--set", "haptic.profile=quick"], "haptic.profile: not among the nodes"),
    (["arm", "--nodes", "haptic", "--pacing", "realtime"], "sim is not among the nodes"),
    (["arm", "--set", "sim.x=[1,"], "not valid YAML"),
    (["arm", "--set", "sim.bottle=1"], "no parameter 'bottle'"),
    (["arm", "--domain", "300"], "got 300"),
])
def test_main_refuses_with_one_line(argv, named, no_graph, capsys):
    assert rig.main(argv) == 2
    err = capsys.readouterr().err
    assert named in err and err.startswith("rig: ") and len(err.strip().splitlines()) == 1, err


def test_main_refuses_a_log_dir_that_is_a_file(tmp_path, no_graph, capsys):
    f = tmp_path / "f"
    f.write_text("x")
    assert rig.main(["arm", "--nodes", "sim", "--log-dir", str(f)]) == 2
    assert f"{f} is a file" in capsys.readouterr().err


def test_an_unknown_rig_is_refused(no_graph, capsys):
    """It used to start the arm rig's default graph without a parameter file (and its recorder wrote
    data/run/ into the current folder)."""
    with pytest.raises(SystemExit) as e:
        rig.main(["nosuchrig"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "'nosuchrig'" in err and "ball_in_box" in err
