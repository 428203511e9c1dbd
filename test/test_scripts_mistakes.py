"""A new user's mistakes on the scripts' command lines end in one message naming what was wrong and
a non-zero exit, before anything starts: no traceback, no hang, no option silently ignored. The
jobs are called in-process (their checks run before any graph; a started node fails the test) or
through their script; nothing here starts a ROS graph."""
import subprocess
import sys

import pytest

from lfd_nodes.launch import ROOT, Graph, LaunchError

SCRIPTS = ROOT / "scripts"


@pytest.fixture
def no_graph(monkeypatch):
    """Any attempt to start a node, or to calibrate a tool, fails the test."""
    def refuse(*a, **k):
        pytest.fail("a node was started")
    monkeypatch.setattr(Graph, "start", refuse)
    from lfd_nodes.jobs import ball_in_box
    monkeypatch.setattr(ball_in_box, "ensure_calibration", lambda *a, **k: pytest.fail("calibrated"))


def _error(capsys, main, argv):
    """Run ``main(argv)``; (exit code, stderr). argparse errors exit 2 through SystemExit."""
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    return rc, capsys.readouterr().err


@pytest.fixture
def afile(tmp_path):
    f = tmp_path / "notes.txt"
    f.write_text("x\n")
    return f


# ---------------------------------------------------------------- lfd.sh arm (lfd_nodes.jobs.record)
@pytest.mark.parametrize("args, named", [
    (["--episodes", "0"], "argument --episodes: must be a whole number >= 1, got '0'"),   # sim: 0 = endless
    (["--episodes", "-2"], "got '-2'"),                            # was the sim's traceback in its log
    (["--duration", "0"], "argument --duration: must be a finite number > 0, got '0'"),
    (["--duration", "nan"], "got 'nan'"),
    (["--rig", "nosuch"], "invalid choice: 'nosuch'"),
])
def test_record_arguments(tmp_path, no_graph, capsys, args, named):
    from lfd_nodes.jobs import record

    rc, err = _error(capsys, record.main, ["--rig", "arm", "--out", str(tmp_path / "ds"), *args])
    assert rc == 2 and named in err, err
    assert not (tmp_path / "ds").exists()


def test_record_out_is_a_file(afile, no_graph, capsys):
    from lfd_nodes.jobs import record

    rc, err = _error(capsys, record.main, ["--rig", "arm", "--out", str(afile)])
    assert rc == 2 and f"{afile} is a file, not a folder" in err, err    # was a FileExistsError traceback


def test_no_episodes_never_starts_a_graph(tmp_path, no_graph):
    from lfd_nodes.jobs.record import record, run_episodes
    from lfd_nodes.launch import NodeSpec

    with pytest.raises(LaunchError, match="episodes must be a whole number >= 1, got 0"):
        record("arm", tmp_path / "ds", episodes=0, seed=0, pacing="lockstep", duration_s=1.0)
    with pytest.raises(LaunchError, match="no episodes to run"):
        run_episodes("arm", [], NodeSpec("sim", params={"episodes": 0}), log_dir=tmp_path, timeout_s=1,
                     what="trials")


def test_lfd_arm_out_without_its_folder():
    r = subprocess.run([str(SCRIPTS / "lfd.sh"), "arm", "--out"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "argument --out: expected one argument" in r.stderr, r.stderr
    assert "unbound variable" not in r.stderr


# ---------------------------------------------------------------- lfd.sh ball_in_box / pouring / table_assembly
@pytest.mark.parametrize("args, named", [
    (["--demos-per-position", "0"], "--demos-per-position: must be a whole number >= 1"),   # was an endless episode
    (["--name", ""], "argument --name: must name a dataset folder"),
    (["--eval-args=--bogus"], "unrecognized arguments: --bogus"),              # was found after the recording
    (["--eval-args", "--parallel 0"], "argument --parallel: must be a whole number >= 1"),
    (["--eval-args", "--methods nope"], "unknown method(s) ['nope']"),
    (["--record-only", "--eval-args", "--parallel 2"], "--eval-args has no effect with --record-only"),
    (["--reuse", "--demos-per-position", "2"], "--demos-per-position: recording options"),
])
def test_ball_in_box_arguments(tmp_path, no_graph, capsys, args, named):
    from lfd_nodes.jobs import ball_in_box

    rc, err = _error(capsys, ball_in_box.main, ["--out-root", str(tmp_path), "--name", "x", *args])
    assert rc == 2 and named in err, err


def test_ball_in_box_results_is_a_file(afile, tmp_path, no_graph, capsys):
    from lfd_nodes.jobs import ball_in_box

    rc, err = _error(capsys, ball_in_box.main, ["--out-root", str(tmp_path), "--results", str(afile)])
    assert rc == 2 and "is a file, not a folder" in err, err


@pytest.mark.parametrize("args, named", [
    (["--executions", "1"], "argument --executions: must be a whole number >= 2"),
    (["--drinks", "0"], "argument --drinks: must be a whole number >= 1"),      # was the haptic's traceback
    (["--duration", "0"], "argument --duration: must be a finite number > 0"),
    (["--parallel", "0"], "argument --parallel: must be a whole number >= 1"),  # was found after recording
    (["--reuse", "--record-only"], "--record-only with --reuse leaves nothing to do"),
    (["--reuse", "--drinks", "3"], "--drinks: recording options"),
    (["--reuse"], "--reuse: no bags in"),                                       # it recorded a new dataset
])
def test_pouring_arguments(tmp_path, no_graph, capsys, args, named):
    from lfd_nodes.jobs import pouring

    rc, err = _error(capsys, pouring.main, ["--out-root", str(tmp_path), "--name", "x", *args])
    assert rc in (1, 2) and named in err, err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("args, named", [
    (["--demos", "3"], "argument --demos: must be a whole number >= 4"),
    (["--trials", "0"], "argument --trials: must be a whole number >= 1"),      # 0 trials: an endless episode
    (["--ablation-leg-trials", "-1"], "must be a whole number >= 0"),
    (["--dataset", "{tmp}/nope"], "--dataset {tmp}/nope: no such dataset folder"),   # was a traceback
    (["--dataset", "{tmp}/empty"], "no *.mcap bags"),
    (["--dataset", "{tmp}/ds", "--demos", "8"], "--demos shapes a recording"),
    (["--dataset", "{tmp}/ds", "--models", "{tmp}/nope"], "no such models folder"),
    (["--dataset", "{tmp}/ds", "--models", "{tmp}/empty"], "no full.npz, force_only.npz, leg_only.npz"),
])
def test_table_assembly_arguments(tmp_path, no_graph, capsys, args, named):
    from lfd_nodes.jobs import table_assembly

    (tmp_path / "empty").mkdir()
    (tmp_path / "ds").mkdir()
    (tmp_path / "ds" / "demo_000.mcap").write_bytes(b"")
    args = [a.format(tmp=tmp_path) for a in args]
    rc, err = _error(capsys, table_assembly.main, ["--name", "x", "--results", str(tmp_path / "r"), *args])
    assert rc == 2 and named.format(tmp=tmp_path) in err, err


@pytest.mark.parametrize("args, named", [
    (["--parallel", "0"], "argument --parallel: must be a whole number >= 1"),
    (["--cap", "0"], "argument --cap: must be a finite number > 0"),
    (["--random", "-1"], "argument --random: must be a whole number >= 0"),
    (["--methods", ","], "names no method"),
    (["--trials-per-position", "0", "--random", "0", "--overshoot", "0"], "no trial to run"),
    (["--start-motion", "-0.1"], "--start-motion -0.1: must be a number of rad in [0, pi)"),
])
def test_evaluate_ball_in_box_arguments(tmp_path, no_graph, capsys, args, named):
    from lfd_nodes.jobs import evaluate_ball_in_box

    rc, err = _error(capsys, evaluate_ball_in_box.main, [str(tmp_path), *args])
    assert rc == 2 and named in err, err


def test_evaluate_jobs_name_a_missing_dataset(tmp_path, no_graph, capsys):
    from lfd_nodes.jobs import evaluate_ball_in_box, evaluate_pouring

    for main in (evaluate_ball_in_box.main, evaluate_pouring.main):
        rc, err = _error(capsys, main, [str(tmp_path / "nope"), "--results", str(tmp_path / "r")])
        assert rc in (1, 2) and "nope: no such dataset folder" in err and "Traceback" not in err, err
    assert not (tmp_path / "r").exists()


def test_evaluate_pouring_report_only_refuses_an_unknown_option(tmp_path, capsys):
    """``--report-only --reslts DIR`` (a typo) re-rendered the default results/pouring instead."""
    from lfd_nodes.jobs import evaluate_pouring

    rc, err = _error(capsys, evaluate_pouring.main, ["--report-only", "--reslts", str(tmp_path)])
    assert rc == 2 and "unrecognized arguments: --reslts" in err, err


# ---------------------------------------------------------------- learn.sh
def test_learners_name_a_bag_given_for_its_folder(tmp_path, capsys):
    from lfd_nodes.jobs import learn, learn_pouring, learn_table

    bag = tmp_path / "demo_000.mcap"
    bag.write_bytes(b"")
    for main, argv in ((learn.main, ["ball_in_box", str(bag)]), (learn_pouring.main, [str(bag)]),
                       (learn_table.main, ["--dataset", str(bag)])):
        rc, err = _error(capsys, main, argv)
        assert rc == 1 and "a file, not a dataset folder" in err and str(tmp_path) in err, err
    rc, err = _error(capsys, learn_table.main, ["--dataset", str(tmp_path / "nope")])
    assert rc == 1 and "no such dataset folder" in err, err      # was "no *.mcap bags"


@pytest.mark.parametrize("main_name, argv, named", [
    ("learn", ["nosuchrig", "{tmp}"], "invalid choice: 'nosuchrig'"),
    ("learn_pouring", ["{tmp}", "--k", "0"], "argument --k: must be a whole number >= 1"),
    ("learn_pouring", ["{tmp}", "--rate", "0"], "argument --rate: must be a finite number > 0"),
    ("learn_table", ["--dataset", "{tmp}", "--rate", "0"], "argument --rate"),    # a ZeroDivisionError
    ("learn_table", ["--dataset", "{tmp}", "--components", "0"], "argument --components"),
])
def test_learner_arguments(tmp_path, capsys, main_name, argv, named):
    import importlib

    main = importlib.import_module(f"lfd_nodes.jobs.{main_name}").main
    rc, err = _error(capsys, main, [a.format(tmp=tmp_path) for a in argv])
    assert rc == 2 and named in err, err


def test_learn_table_rate_zero_is_named(tmp_path):
    from lfd_nodes.bag.dataset import DatasetError
    from lfd_nodes.jobs.learn_table import load_table_dataset

    with pytest.raises(DatasetError, match="rate_hz 0 must be a positive number"):
        load_table_dataset(tmp_path, rate_hz=0)


# ---------------------------------------------------------------- bag.sh, render.sh, calibrate.sh
def test_recover_into_a_folder(tmp_path):
    """``recover IN DIR --force`` was an IsADirectoryError traceback."""
    from bag_fixtures import write_demo_bag
    from lfd_nodes.bag.tools import main

    bag = tmp_path / "demo_000.mcap"
    write_demo_bag(bag, n=20)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(bag.read_bytes()[:-40])
    (tmp_path / "out").mkdir()
    for extra in ([], ["--force"]):
        r = subprocess.run([sys.executable, "-m", "lfd_nodes.bag", "recover", str(cut), str(tmp_path / "out"),
                            *extra], capture_output=True, text=True, timeout=60, cwd=ROOT)
        assert r.returncode == 1 and "is a folder; name the output file" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr
    assert main(["check", str(bag)]) == 0


def test_bag_script_without_arguments_exits_non_zero():
    r = subprocess.run([str(SCRIPTS / "bag.sh")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "usage:" in r.stderr, (r.returncode, r.stderr)


def test_render_out_checked_before_rendering(tmp_path, capsys, monkeypatch):
    from lfd_nodes.eval import render

    monkeypatch.setattr(render, "render_bag", lambda *a, **k: pytest.fail("rendered"))
    bag = tmp_path / "trial_000.mcap"
    rc, err = _error(capsys, render.main, [str(bag), "--out", str(tmp_path)])
    assert rc == 2 and "is a folder; name the video file" in err, err       # imageio failed after rendering
    rc, err = _error(capsys, render.main, [str(bag), "--out", str(tmp_path / "nope" / "x.mp4")])
    assert rc == 2 and f"the folder {tmp_path / 'nope'} does not exist" in err, err   # was a traceback


def test_calibrate_out_is_a_folder(tmp_path, capsys, monkeypatch):
    from lfd_nodes.jobs import calibrate

    monkeypatch.setattr(calibrate, "calibrate", lambda *a, **k: pytest.fail("calibrated"))
    rc, err = _error(capsys, calibrate.main, ["--rig", "arm", "--out", str(tmp_path)])
    assert rc == 2 and "is a folder; name the calibration file" in err, err   # an IsADirectoryError after it


@pytest.mark.parametrize("argv, named", [
    (["learn.sh", "table_assembly", "--components", "3"], "the dataset folder comes first"),
    (["bench.sh", "--quik"], "unknown option(s) '--quik'"),          # ignored: the full benchmarks ran
    (["bench.sh", "--quick", "extra"], "it takes only --quick"),
])
def test_shell_scripts_name_a_misplaced_or_unknown_option(argv, named):
    import os
    import signal

    # its own process group, killed on a timeout: a bench.sh that ignored the option again would
    # otherwise leave the benchmarks it started running
    p = subprocess.Popen([str(SCRIPTS / argv[0]), *argv[1:]], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True)
    try:
        _, err = p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGTERM)
        p.communicate()
        pytest.fail(f"{argv} did not stop at once")
    assert p.returncode == 2 and named in err, (p.returncode, err)
