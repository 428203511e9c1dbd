"""The tool calibration job (lfd_nodes.jobs.calibrate) against the rigs' true payloads."""
import json

import numpy as np
import pytest

from calibration_fixtures import calibrated
from lfd_nodes.jobs import calibrate as job
from lfd_nodes.signal.ft_filter_core import Calibration


def test_arm_tool_identified_within_tolerance():
    result, (mass, com, inertia) = calibrated("arm", unit_seed=1, seed=2)
    tool = result.calibration.tool
    # tolerances: 2 g and 0.5 mm (measured 0.07 g, 0.01 mm); nominal is 4.5 mm off
    assert tool.mass == pytest.approx(mass, abs=2e-3)
    np.testing.assert_allclose(tool.com, com, atol=5e-4)
    assert np.linalg.norm(result.nominal.com - com) > 4e-3
    assert result.condition_number < 2.0
    # inertia from the wrist sinusoids: within 0.1 g·m² per entry (~13 %; measured < 4 %)
    assert result.inertia_source == "identified"
    np.testing.assert_allclose(tool.inertia, inertia, atol=1e-4)
    assert np.all(result.static_residual_rms[:3] < 0.02)      # N, a few noise σ / √n


def test_ball_in_box_empty_container_identified_within_tolerance():
    result, (mass, com, inertia) = calibrated("ball_in_box")
    c = result.calibration
    assert c.rig == "ball_in_box" and c.info["with_ball"] is False
    # 2 g and 3 mm: the compliant mount bends by ~1° differently in each pose,
    # which a rigid fit absorbs as a ~2 mm shift across the tool axis (measured)
    assert c.tool.mass == pytest.approx(mass, abs=2e-3)
    assert np.linalg.norm(c.tool.com - com) < 3e-3
    assert abs(c.tool.com[2] - com[2]) < 5e-4                 # along the tool axis
    assert result.condition_number < 2.0
    eig = np.linalg.eigvalsh(c.tool.inertia)
    assert eig.min() > 0


def test_main_writes_a_calibration_file(tmp_path, monkeypatch, capsys):
    result, _ = calibrated("arm", unit_seed=1, seed=2)
    monkeypatch.setattr(job, "calibrate", lambda *a, **k: result)
    out = tmp_path / "cal" / "arm.json"
    assert job.main(["--rig", "arm", "--out", str(out), "--unit-seed", "1"]) == 0
    loaded = Calibration.load(out)
    assert loaded.tool.mass == result.calibration.tool.mass
    np.testing.assert_array_equal(loaded.bias, result.calibration.bias)
    np.testing.assert_array_equal(loaded.tool.inertia, result.calibration.tool.inertia)
    info = json.loads(out.read_text())["info"]
    assert info["nominal"]["mass"] == pytest.approx(0.65) and len(info["poses"]) == len(job.STATIC_POSES)
    printed = capsys.readouterr().out
    assert "condition number" in printed and "nominal" in printed and str(out) in printed


def test_unknown_rig_is_refused():
    with pytest.raises(ValueError, match="unknown rig"):
        job.calibrate("no_such_rig")
    with pytest.raises(SystemExit):
        job.main(["--rig", "no_such_rig"])


def test_calibration_file_problems_are_named(tmp_path):
    # another rig's tool, a missing field and a field of the wrong kind: each refused by name
    import json

    import numpy as np

    from lfd_nodes.signal.compensation import ToolParameters
    from lfd_nodes.signal.ft_filter_core import Calibration, CalibrationError

    good = Calibration(tool=ToolParameters(mass=4.402, com=np.array([0.0, 0.0, 0.1]), inertia=np.eye(3) * 0.1),
                       bias=np.zeros(6), rig="table_assembly")
    path = tmp_path / "table_assembly.json"
    path.write_text(good.to_json())
    assert Calibration.load(path, rig="table_assembly").tool.mass == 4.402
    assert Calibration.load(path).rig == "table_assembly"          # no rig asked: not compared
    with pytest.raises(CalibrationError, match=r"is the tool of rig 'table_assembly' \(4.402 kg\); this "
                                               r"filter runs rig 'pouring': .*scripts/calibrate.sh pouring"):
        Calibration.load(path, rig="pouring")
    d = json.loads(good.to_json())
    del d["com"]
    path.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match="missing field 'com'"):
        Calibration.load(path)
    d = json.loads(good.to_json())
    d["mass"] = "abc"
    path.write_text(json.dumps(d))
    with pytest.raises(CalibrationError, match="field 'mass' = 'abc' is not a number"):
        Calibration.load(path)
    for bad in (np.diag([1.0, 0.1, 0.1]), np.diag([0.1, 0.1, -0.01])):   # triangle inequality; negative
        d = json.loads(good.to_json())
        d["inertia"] = bad.tolist()
        path.write_text(json.dumps(d))
        with pytest.raises(CalibrationError, match="is not a rigid body's"):
            Calibration.load(path)
    d["inertia"] = np.zeros((3, 3)).tolist()                              # none: accepted, as documented
    path.write_text(json.dumps(d))
    assert not Calibration.load(path).tool.inertia.any()


def test_ft_filter_node_without_a_calibration_says_so_in_one_line(tmp_path):
    # the node process itself: exit 1, one FATAL line naming the file and the command for this rig,
    # no traceback (a fresh clone's first `scripts/rig.sh ball_in_box` met a 16-line one)
    import os
    import subprocess
    import sys

    from graph_util import fresh_domain_id

    missing = tmp_path / "no_calibration.json"
    env = {**os.environ, "ROS_DOMAIN_ID": str(fresh_domain_id())}
    r = subprocess.run([sys.executable, "-m", "lfd_nodes.nodes.ft_filter", "--ros-args", "-p", "rig:=ball_in_box",
                        "-p", f"calibration_file:={missing}"], capture_output=True, text=True, env=env, timeout=60)
    out = r.stdout + r.stderr
    assert r.returncode == 1, out
    assert f"cannot start: calibration file {missing} does not exist; run scripts/calibrate.sh ball_in_box" in out
    assert "Traceback" not in out, out
