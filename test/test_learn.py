"""lfd_nodes.jobs.learn: MI selection, BIC pick, model file and provenance on synthetic demonstrations
(the synthetic commands are velocities by design, so most tests learn `output_kind="velocity"`)."""
import hashlib
import re

import numpy as np
import pytest

from lfd_nodes.bag import BagWriter, open_bag
from lfd_nodes.bag.dataset import DatasetError, load_dataset
from lfd_nodes.bag.metadata import config_hash
from lfd_nodes.jobs.learn import (LearnError, check_settings, intended_motion, learn, load_training_data, main,
                                  parse_states, training_settings)
from lfd_nodes.learning.model_io import load_model
from test_dataset import write_bag

# A ball-in-box-like task of four phases. Tx separates {P0, P3} from {P1, P2}, Ty separates P2.
# P0 and P3 feel the same (perceptual aliasing, thesis §4.2.2) but call for different joint
# velocities, so only the order of the phases tells them apart. Fy is the force that makes the
# same torque about the sensor (Tx over an 8 cm lever arm) plus its own noise: as informative as
# Tx but redundant with it. Fx, Fz (the tool weight) and Tz carry nothing about the task.
TX = np.array([0.6, -0.6, -0.6, 0.6])
TY = np.array([0.5, 0.5, -0.5, 0.5])
W = np.array([[0.20, -0.10, 0.05, 0.00, 0.10, -0.05],
              [-0.15, 0.10, 0.00, 0.10, -0.10, 0.05],
              [0.05, 0.20, -0.10, -0.10, 0.00, 0.10],
              [-0.05, -0.20, 0.10, 0.05, -0.15, -0.10]])
NAMES = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")


def phase_demo(rng):
    """One demonstration at 1 kHz; phase lengths are whole 40 ms periods so that no learning
    period at 25, 50 or 100 Hz mixes two phases (clear data for the BIC check)."""
    phase = np.repeat(np.arange(4), 40 * rng.integers(18, 26, size=4))
    n = len(phase)
    tx = TX[phase] + 0.3 * rng.normal(size=n)
    ty = TY[phase] + 0.3 * rng.normal(size=n)
    fy = tx / 0.08 + rng.normal(size=n)
    wrench = np.column_stack([rng.normal(size=n), fy, -9.81 * 0.8 + 0.5 * rng.normal(size=n), tx, ty,
                              0.05 * rng.normal(size=n)])
    vel = W[phase] + 0.05 * rng.normal(size=(n, 6))
    return wrench, vel, np.cumsum(vel, axis=0) * 1e-3


def write_phase_dataset(folder, n_demos=6, seed=0, **kw):
    rng = np.random.default_rng(seed)
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n_demos):
        write_bag(folder / f"demo_{i:03d}.mcap", *phase_demo(rng), index=i, seed=seed + i, **kw)
    return folder


@pytest.fixture(scope="module")
def phases(tmp_path_factory):
    return write_phase_dataset(tmp_path_factory.mktemp("phases") / "run0")


def _quiet(lines):
    return lines.append


# ----------------------------------------------------------------------------- selection
def test_mifs_u_keeps_one_of_a_redundant_pair_then_the_complementary_torque(phases, tmp_path):
    _, report = learn(phases, tmp_path / "k2.npz", rig="ball_in_box", output_kind="velocity", k=2, n_states_range=(4, 4),
                      sensitivity=False, progress=_quiet([]))
    first = report["selection"]["steps"][0]
    plain = dict(zip(first["candidates"], first["mean_mi"]))
    # Ranked by plain MI, the two best are the redundant pair: picking by Eq. (3.5) alone would fail.
    assert set(sorted(plain, key=plain.get)[-2:]) == {"Tx", "Fy"}, plain
    selected = report["features"]["selected"]
    assert selected[0] in ("Tx", "Fy") and selected[1] == "Ty", report["selection"]["steps"]
    second = report["selection"]["steps"][1]
    conditional = dict(zip(second["candidates"], second["mean_mi"]))
    other = {"Tx", "Fy"}.difference(selected[:1]).pop()
    assert conditional["Ty"] > 1.5 * conditional[other] > 3 * max(conditional[c] for c in ("Fx", "Fz", "Tz"))
    assert report["features"]["selected_indices"] == [NAMES.index(n) for n in selected]
    assert np.asarray(report["selection"]["mi_table"]["mi"]).shape == (6, 6)

    _, thr = learn(phases, tmp_path / "phi.npz", rig="ball_in_box", output_kind="velocity", selection="threshold", phi=0.4,
                   n_states_range=(4, 4), sensitivity=False, progress=_quiet([]))
    assert thr["features"]["selected"] == selected
    stop = thr["selection"]["steps"][-1]
    assert stop["chosen"] is None and stop["ratio"] < 0.4 < thr["selection"]["steps"][1]["ratio"]


# ----------------------------------------------------------------------------- BIC, model file
def test_bic_picks_the_four_phases_at_every_rate_and_reports_progress(phases, tmp_path):
    lines = []
    # the synthetic commands are piecewise constant without a hand's noise: learned raw
    model, report = learn(phases, tmp_path / "m.npz", rig="ball_in_box", output_kind="velocity", k=2, n_states_range=(2, 6),
                          output_cutoff_hz=None, progress=lines.append)
    assert report["n_states"] == model.n_states == 4
    bic = [r["bic"] for r in report["bic"]]
    assert [r["n_states"] for r in report["bic"]] == [2, 3, 4, 5, 6] and int(np.argmin(bic)) == 2
    assert [(c["rate_hz"], c["n_states"]) for c in report["sensitivity"]] == [(25.0, 4), (100.0, 4)]
    fits = [ln for ln in lines if re.search(r"\d+ states: log-likelihood +-?\d+\.\d +BIC +-?\d+\.\d .* \d+\.\d s$", ln)]
    assert len(fits) == 15, lines
    assert sum("[100 Hz]" in ln for ln in fits) == 5

    # Each state, mapped back to physical units, is one phase's commanded velocity.
    scale, mean = np.array(report["scaling"]["scale"]), np.array(report["scaling"]["mean"])
    means = model.means_ * scale + mean
    out = report["features"]["output_columns"]
    err = np.abs(means[:, out][:, None, :] - W[None]).max(axis=2)  # (state, phase)
    assert sorted(np.argmin(err, axis=1).tolist()) == [0, 1, 2, 3] and err.min(axis=1).max() < 0.01, err


def test_saved_model_loads_with_scaling_and_provenance(phases, tmp_path):
    path = tmp_path / "models" / "ball_in_box" / "run0.npz"
    model, report = learn(phases, path, rig="ball_in_box", output_kind="velocity", k=2, n_states_range=(3, 5), seed=3,
                          output_cutoff_hz=None, sensitivity=False, progress=_quiet([]))
    loaded = load_model(path)
    np.testing.assert_array_equal(loaded.means_, model.means_)
    np.testing.assert_array_equal(loaded.transmat_, model.transmat_)
    extra = loaded.header_extra_
    assert extra["learning_rate_hz"] == 50.0 and extra["rig"] == "ball_in_box" and extra["n_states"] == 4
    assert extra["output_filter"] is None and prov_cutoff(extra) is None
    sel = extra["features"]["selected_indices"]
    data = load_dataset(phases, rate_hz=50)
    columns = np.hstack([data.inputs[:, sel], data.outputs])
    np.testing.assert_allclose(extra["scaling"]["mean"], columns.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(extra["scaling"]["scale"], columns.std(axis=0), rtol=1e-12)
    assert loaded.means_.shape == (4, 8) and extra["features"]["input_columns"] == [0, 1]
    assert extra["training"]["lengths"] == data.lengths.tolist()
    prov = extra["provenance"]
    bags = sorted(phases.glob("*.mcap"))
    assert [b["name"] for b in prov["bags"]] == [b.name for b in bags]
    assert [b["sha256"] for b in prov["bags"]] == [hashlib.sha256(b.read_bytes()).hexdigest() for b in bags]
    assert prov["config"]["seed"] == 3 and prov["config"]["n_states_range"] == [3, 5]
    assert prov["config_hash"] == config_hash(prov["config"])
    assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", prov["git_sha"])      # a git checkout: never "unknown"
    assert report["model_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()


def _strip_task_topics(src, dst):
    bag = open_bag(src)
    with BagWriter(dst) as out:
        ids = {}
        for cid, channel in sorted(bag.channels.items()):
            if "/task/" in channel.topic:
                continue
            schema = bag.schemas[channel.schema_id]
            ids[channel.topic] = out.add_channel(channel.topic, schema.name, schema.data, channel.metadata)
        for topic, _, log_time, data in bag.messages():
            if topic in ids:
                out.write(ids[topic], log_time, data)
        for name, values in bag.metadata_records:
            out.write_metadata(name, values)


def test_model_is_identical_without_the_task_topics(phases, tmp_path):
    stripped = tmp_path / "stripped"
    stripped.mkdir()
    for bag in sorted(phases.glob("*.mcap")):
        _strip_task_topics(bag, stripped / bag.name)
    assert {"/task/events", "/task/ball"} <= set(open_bag(phases / "demo_000.mcap").topics)
    assert not any("task" in t for t in open_bag(stripped / "demo_000.mcap").topics)
    kw = dict(rig="ball_in_box", n_states_range=(3, 5), sensitivity=False, progress=_quiet([]))
    learn(phases, tmp_path / "full.npz", **kw)
    learn(stripped, tmp_path / "stripped.npz", **kw)
    with np.load(tmp_path / "full.npz") as a, np.load(tmp_path / "stripped.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for name in a.files:
            if name != "__header__":
                np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    ea, eb = load_model(tmp_path / "full.npz").header_extra_, load_model(tmp_path / "stripped.npz").header_extra_
    for extra in (ea, eb):
        prov = extra.pop("provenance")
        assert len(prov["bags"]) == 6
    strip_times = lambda rows: [{k: v for k, v in r.items() if k != "seconds"} for r in rows]  # noqa: E731
    ea["bic"], eb["bic"] = strip_times(ea["bic"]), strip_times(eb["bic"])
    assert ea == eb


# ----------------------------------------------------------------------------- CLI and errors
def test_cli_prints_the_summary(phases, tmp_path, capsys):
    out = tmp_path / "cli.npz"
    assert main(["ball_in_box", str(phases), "--out", str(out), "--states", "3:5", "--k", "2", "--no-sensitivity",
                 "--output-kind", "velocity", "--output-cutoff", "0"]) == 0
    text = capsys.readouterr().out
    assert "selected inputs (mifs_u, k=2):" in text and re.search(r"\n  Ty  I\(x;Y\) = 0\.\d{3} nats", text)
    assert "BIC pick: 4 states" in text and f"model: {out}" in text and out.exists()


def prov_cutoff(extra):
    return extra["provenance"]["config"]["output_cutoff_hz"]


def test_intended_motion_removes_the_hand_noise_without_delaying_the_motion():
    rate, t = 50.0, np.arange(400) / 50.0
    motion = 0.2 * np.sin(2 * np.pi * 0.4 * t)                 # a deliberate movement, 0.4 Hz
    tremor = 0.1 * np.sin(2 * np.pi * 10.0 * t)                 # physiological tremor
    y = np.column_stack([motion + tremor, -motion])
    out = intended_motion(np.vstack([y, y[:3]]), np.array([400, 3]), rate, 1.5)
    inner = slice(50, 350)                                       # away from the padded edges
    assert np.abs(out[:400][inner, 0] - motion[inner]).max() < 0.02    # tremor gone, motion kept
    lag = np.argmax(np.correlate(out[:400, 1], -motion, "full")) - 399
    assert lag == 0                                              # zero phase
    np.testing.assert_array_equal(out[400:], y[:3])              # too short to filter: as is
    assert intended_motion(y, np.array([400]), rate, None) is y
    with pytest.raises(LearnError, match="output_cutoff_hz 20"):
        check_settings(50.0, "mifs_u", 3, 0.4, 20.0)


def test_learned_outputs_are_the_filtered_commands_and_the_header_says_so(phases, tmp_path):
    _, report = learn(phases, tmp_path / "f.npz", rig="ball_in_box", output_kind="velocity", k=2, n_states_range=(4, 4),
                      sensitivity=False, progress=_quiet([]))
    assert report["output_filter"] == {"kind": "butterworth_zero_phase", "order": 2, "cutoff_hz": 1.5}
    assert prov_cutoff(report) == 1.5
    raw = load_dataset(phases, rate_hz=50)
    data = load_training_data(phases, rate_hz=50, output_cutoff_hz=1.5)
    np.testing.assert_array_equal(data.inputs, raw.inputs)
    np.testing.assert_allclose(data.outputs, intended_motion(raw.outputs, raw.lengths, 50.0, 1.5))
    sel = report["features"]["selected_indices"]
    np.testing.assert_allclose(report["scaling"]["mean"], np.hstack([data.inputs[:, sel], data.outputs]).mean(0))


def test_bad_settings_and_datasets_fail_clearly(phases, tmp_path, capsys):
    assert parse_states("2:10") == (2, 10) and parse_states("5") == (5, 5) and parse_states("2-10") == (2, 10)
    for bad in ("5:2", "0:3", "a:b", "1:2:3"):
        with pytest.raises(LearnError, match="states"):
            parse_states(bad)
    with pytest.raises(LearnError, match="selection 'pca'"):
        learn(phases, tmp_path / "x.npz", rig="ball_in_box", output_kind="velocity", selection="pca", progress=_quiet([]))
    with pytest.raises(LearnError, match="k 7"):
        learn(phases, tmp_path / "x.npz", rig="ball_in_box", output_kind="velocity", k=7, progress=_quiet([]))
    with pytest.raises(DatasetError, match="'ball_in_box' demonstration in a dataset learned for rig 'arm'"):
        learn(phases, tmp_path / "x.npz", rig="arm", progress=_quiet([]))
    # the rigs with learners of their own are sent there by name, and nothing is written
    for rig, module in (("pouring", "learn_pouring"), ("table_assembly", "learn_table")):
        with pytest.raises(LearnError, match=f"has its own learner: scripts/learn.sh {rig} .*{module}"):
            learn(phases, tmp_path / "x.npz", rig=rig, progress=_quiet([]))
    assert not (tmp_path / "x.npz").exists()
    still = tmp_path / "still"
    still.mkdir()
    wrench, vel, q = phase_demo(np.random.default_rng(0))
    write_bag(still / "demo_000.mcap", wrench, 0 * vel, 0 * q)
    with pytest.raises(LearnError, match="constant in every demonstration: there is no motion"):
        learn(still, tmp_path / "x.npz", rig="ball_in_box", output_kind="velocity", progress=_quiet([]))
    (tmp_path / "empty").mkdir()
    assert main(["ball_in_box", str(tmp_path / "empty"), "--out", str(tmp_path / "y.npz")]) == 1
    assert "no *.mcap bags" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists() and not (tmp_path / "y.npz").exists()


# ----------------------------------------------------------------------------- BIC range at its edge
def _clusters(n_clusters, seed=0):
    """Well-separated 2-D clusters, one sequence: BIC falls until ``n_clusters`` states."""
    rng = np.random.default_rng(seed)
    centres = 6.0 * np.column_stack([np.cos(np.arange(n_clusters)), np.sin(np.arange(n_clusters))])
    z = np.vstack([c + 0.3 * rng.normal(size=(60, 2)) for c in centres])
    return z, np.array([len(z)])


def test_bic_sweep_extends_a_range_whose_lowest_bic_is_at_its_top():
    from lfd_nodes.jobs.learn import BIC_PATIENCE, bic_sweep

    z, lengths = _clusters(5)
    lines = []
    best, rows = bic_sweep(z, lengths, (2, 3), seed=0, progress=lines.append, extend_to=12)
    tried = [r["n_states"] for r in rows]
    assert best.n_states == 5
    # went on past 3, and stopped once the BIC_PATIENCE numbers past the lowest were both higher
    assert tried == list(range(2, 5 + BIC_PATIENCE + 1))
    assert all(r["bic"] > rows[tried.index(5)]["bic"] for r in rows if r["n_states"] > 5)
    assert any("extending the range" in line for line in lines)


def test_bic_sweep_keeps_to_the_range_without_a_cap_or_for_one_number():
    from lfd_nodes.jobs.learn import bic_sweep

    z, lengths = _clusters(5)
    best, rows = bic_sweep(z, lengths, (2, 3), seed=0, progress=_quiet([]), extend_to=None)
    assert [r["n_states"] for r in rows] == [2, 3] and best.n_states == 3
    best, rows = bic_sweep(z, lengths, (2, 2), seed=0, progress=_quiet([]), extend_to=12)
    assert [r["n_states"] for r in rows] == [2]
    # an extension stops at the cap, and says the pick is there
    lines = []
    best, rows = bic_sweep(z, lengths, (2, 3), seed=0, progress=lines.append, extend_to=4)
    assert [r["n_states"] for r in rows] == [2, 3, 4] and best.n_states == 4
    assert any("at the cap 4" in line for line in lines)


def test_bic_sweep_extends_with_the_fit_it_is_given():
    # the pouring learner hands its left-to-right fit to the same sweep: the extension rule and the
    # rows are the sweep's, the scores and any extra column the fit's
    from lfd_nodes.jobs.learn import bic_range_note, bic_sweep
    from lfd_nodes.learning.hmm import GaussianHMM

    planned = {2: 90.0, 3: 70.0, 4: 60.0, 5: 50.0, 6: 55.0, 7: 52.0, 8: 40.0}   # lowest at 5, then 8
    fitted = []

    def fit_one(n):
        fitted.append(n)
        model = GaussianHMM(n_states=n)
        model.n_iter_ = 1
        return model, {"n_states": n, "log_likelihood": -planned[n], "n_parameters": n, "bic": planned[n],
                       "converged": True, "topology": "left_to_right"}

    z, lengths = _clusters(2)
    best, rows = bic_sweep(z, lengths, (2, 4), seed=0, progress=_quiet([]), extend_to=20, fit_one=fit_one)
    # 4 was the top and the lowest: on to 5 (lower), 6 and 7 (both higher than 5): stop; 8 never fitted
    assert fitted == [2, 3, 4, 5, 6, 7] and best.n_states == 5
    assert all(r["topology"] == "left_to_right" and "seconds" in r and r["n_iter"] == 1 for r in rows)
    header = {"bic": rows, "n_states": best.n_states,
              "provenance": {"config": {"n_states_range": [2, 4], "states_cap": 20}}}
    assert bic_range_note(header) == ", extended from 2..4: its lowest BIC was at 4"
    # not extended, pick at the top: the note says the pick is the range's
    fitted.clear()
    best, rows = bic_sweep(z, lengths, (2, 4), seed=0, progress=_quiet([]), fit_one=fit_one)
    assert fitted == [2, 3, 4] and best.n_states == 4
    assert "top of the range tried (4), which was not extended" in bic_range_note({"bic": rows, "n_states": 4})
    assert bic_range_note({"bic": rows, "n_states": 3}) == ""      # a pick inside the range: no note


def test_learn_reports_an_extended_range(phases, tmp_path):
    from lfd_nodes.jobs.learn import bic_range_note, format_summary

    # the four phases want 4 states (as in the test above, raw commands): 3 is the range's top,
    # so the sweep goes on to 4 and the two past it, and the pick is 4, not the range's 3
    _, report = learn(phases, tmp_path / "x.npz", rig="ball_in_box", output_kind="velocity", k=2,
                      output_cutoff_hz=None, n_states_range=(2, 3), states_cap=8, sensitivity=False,
                      progress=_quiet([]))
    assert [r["n_states"] for r in report["bic"]] == [2, 3, 4, 5, 6] and report["n_states"] == 4
    assert report["provenance"]["config"]["n_states_range"] == [2, 3]
    assert report["provenance"]["config"]["states_cap"] == 8
    assert "extended from 2..3" in bic_range_note(report) and "extended from 2..3" in format_summary(report)
    with pytest.raises(LearnError, match="states_cap"):
        learn(phases, tmp_path / "y.npz", rig="ball_in_box", n_states_range=(2, 3), states_cap=0,
              sensitivity=False, progress=_quiet([]))


def test_learn_script_sends_each_rig_to_its_learner(tmp_path):
    """scripts/learn.sh <rig>: ball_in_box to lfd_nodes.jobs.learn, pouring to learn_pouring,
    table_assembly to learn_table; each names itself in its error and exits 1."""
    import subprocess

    from lfd_nodes.launch import ROOT

    missing = str(tmp_path / "no_such_dataset")
    for rig, who in (("ball_in_box", "learn:"), ("pouring", "learn_pouring:"), ("table_assembly", "learn_table:")):
        r = subprocess.run([str(ROOT / "scripts" / "learn.sh"), rig, missing], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 1 and r.stderr.startswith(who) and "no_such_dataset" in r.stderr, (rig, r.stderr)
        h = subprocess.run([str(ROOT / "scripts" / "learn.sh"), rig, "--help"], capture_output=True, text=True,
                           timeout=120)
        assert h.returncode == 0 and h.stdout.startswith(f"usage: {who[:-1]}.py"), (rig, h.stdout, h.stderr)
    assert not any(tmp_path.iterdir())


def test_table_learner_refuses_another_rigs_bags_by_name(phases):
    # a ball-in-box dataset handed to the table learner: the rig is named before any missing topic
    from lfd_nodes.jobs.learn_table import load_table_dataset

    with pytest.raises(DatasetError, match="a 'ball_in_box' demonstration in a dataset learned for rig "
                                           "'table_assembly'"):
        load_table_dataset(phases)


def test_table_learner_names_a_cut_bag_and_writes_nothing(tmp_path, capsys):
    # a truncated bag: one line naming it with the recover command, and no models folder made
    from lfd_nodes.jobs.learn_table import main as learn_table_main

    data = tmp_path / "ds"
    data.mkdir()
    (data / "demo_000.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    out = tmp_path / "models"
    assert learn_table_main(["--dataset", str(data), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("learn_table: ") and "demo_000.mcap" in err and "recover" in err, err
    assert not out.exists()


def _hesitant_demo(rng, rest_ticks):
    """A person who waits ``rest_ticks`` ms with the hand still (the pose wanders by < 0.01 rad, the
    wrench is the rest's), then moves: joint_6 turns 0.3 rad/s, joint_5 −0.2 rad/s, for 1.5 s."""
    move = 1500
    n = rest_ticks + move
    vel = np.zeros((n, 6))
    vel[rest_ticks:, 5], vel[rest_ticks:, 4] = 0.3, -0.2
    q = np.cumsum(vel, axis=0) * 1e-3
    q[:rest_ticks] += 0.008 * np.sin(np.arange(rest_ticks)[:, None] * 2e-3 * np.pi)   # the hand's wander
    tx = np.where(np.arange(n) < rest_ticks, 0.05, 0.05 - 0.4 * q[:, 5]) + 0.002 * rng.normal(size=n)
    wrench = np.column_stack([0.01 * rng.normal(size=n), 0.01 * rng.normal(size=n), -7.8 + 0.01 * rng.normal(size=n),
                              tx, 0.02 + 0.002 * rng.normal(size=n), 0.001 * rng.normal(size=n)])
    return wrench, vel, q


@pytest.fixture(scope="module")
def hesitant(tmp_path_factory):
    folder = tmp_path_factory.mktemp("hesitant") / "run0"
    folder.mkdir()
    rng = np.random.default_rng(4)
    for i, rest in enumerate((600, 1000, 0)):
        write_bag(folder / f"demo_{i:03d}.mcap", *_hesitant_demo(rng, rest), index=i, seed=i)
    return folder


def test_the_samples_before_the_persons_first_move_are_not_learned(hesitant, tmp_path):
    """Each demonstration loses its samples from before the first move (a joint > 0.04 rad from the
    start pose) minus the pose lead: the first sample kept is the first whose intended pose is the
    move; the header says how many, and :func:`training_settings` reads the same data back."""
    lines = []
    _, report = learn(hesitant, tmp_path / "h.npz", rig="ball_in_box", k=1, n_states_range=(2, 2),
                      start_motion_rad=0.04, sensitivity=False, progress=lines.append)
    raw = load_dataset(hesitant, rate_hz=50)
    # joint_6 passes 0.04 rad 133 ms into the move: first in the grid point of the period that ends
    # at 140 ms (q is each 20 ms period's last tick), index 6 from the move's start; the lead is 20
    onsets = [600 // 20 + 6, 1000 // 20 + 6, 6]
    expected = [max(0, o - 20) for o in onsets]
    assert report["start_motion"] == {"threshold_rad": 0.04, "lead_periods": 20, "dropped_samples": expected}
    assert report["training"]["lengths"] == [n - d for n, d in zip(raw.lengths.tolist(), expected)]
    assert any("before the person's first move" in ln for ln in lines), lines
    settings = training_settings(report)
    assert settings["start_motion_rad"] == 0.04
    data = load_training_data(hesitant, **settings)
    assert data.lengths.tolist() == report["training"]["lengths"]
    sel = report["features"]["selected_indices"]
    np.testing.assert_allclose(report["scaling"]["mean"], np.hstack([data.inputs[:, sel], data.outputs]).mean(0))
    # what is left of each rest are the lead's samples, whose intended pose is already the move
    for sl, d in zip(data.demo_slices(), expected):
        if d:
            assert np.abs(data.outputs[sl][0]).max() > 0.04
    # off (the default): every sample, and a header that says so (a model from before the option reads
    # the same way)
    _, full = learn(hesitant, tmp_path / "f.npz", rig="ball_in_box", k=1, n_states_range=(2, 2),
                    sensitivity=False, progress=_quiet([]))
    assert full["start_motion"] is None and full["training"]["lengths"] == raw.lengths.tolist()
    assert training_settings({k: v for k, v in full.items() if k != "start_motion"})["start_motion_rad"] is None
    with pytest.raises(LearnError, match="start_motion_rad -0.1"):
        learn(hesitant, tmp_path / "x.npz", rig="ball_in_box", start_motion_rad=-0.1, progress=_quiet([]))
