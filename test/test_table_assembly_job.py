"""Learning the table-assembly skill on synthetic demonstrations (thesis §5.2–5.3): seeded, no ROS."""
import json

import numpy as np
import pytest

from lfd_nodes.control.impedance_policy import ImpedanceModel, ImpedancePolicy
from lfd_nodes.bag.dataset import DatasetError
from lfd_nodes.jobs.learn_table import learn_table, resample_demo
from lfd_nodes.learning.model_io import load_model

from table_synthetic import K_TRUE, dataset


@pytest.fixture(scope="module")
def learned(tmp_path_factory):
    out = tmp_path_factory.mktemp("table_models")
    data, phase, legs = dataset(n_demos=8, seed=3)
    summary = learn_table(None, out, data=data, seed=0, n_init=2, progress=lambda *_: None)
    return out, summary, data, phase, legs


def test_selection_finds_the_torques(learned):
    _, summary, *_ = learned
    sel = summary["selection"]
    # the torques about the sensor locate the push (the thread): Tx and Ty carry the most MI
    assert set(sel["threshold_names"][:2]) <= {"Tx", "Ty", "Fz"}
    assert "Tx" in sel["k3_names"] or "Ty" in sel["k3_names"]


def test_compliant_and_stiff_components_found_by_em(learned):
    out, summary, data, phase, legs = learned
    facts = summary["models"]["full"]
    model = load_model(out / "full.npz")
    assert isinstance(model, ImpedanceModel)
    h, _ = model.responsibilities(data.x, data.wrench, data.leg)
    soft = facts["compliant_components"]
    assert facts["compliant_component"] in soft
    assert h[phase == 0][:, soft].sum(axis=1).mean() > 0.8   # the compliant phase: compliant springs
    owners = [int(np.argmax(h[(phase == 1) & (legs == leg)].mean(axis=0))) for leg in range(4)]
    assert not set(owners) & set(soft) and len(set(owners)) == 4   # one stiff component per leg
    assert facts["trace_ratio_wls"] >= 5.0
    assert facts["trace_ratio_inv"] > 1.0


def test_wls_recovers_the_teachers_stiffness(learned):
    _, summary, *_ = learned
    facts = summary["models"]["full"]
    K = np.asarray(facts["stiffness_wls"])
    for i in range(len(K)):
        if i in facts["compliant_components"]:
            continue
        # the trace and the axis of the pushes (z) come back; the lateral axes, pushed only by
        # +-4 N against per-demo offsets of the attractor, are biased low (errors in variables)
        assert abs(np.trace(K[i]) / np.trace(K_TRUE) - 1) < 0.25, (i, np.diag(K[i]))
        assert abs(K[i][2, 2] / K_TRUE[2, 2] - 1) < 0.1, (i, np.diag(K[i]))
        assert np.all(np.linalg.eigvalsh(K[i]) >= -1e-9)


def test_ablations_and_summary_written(learned):
    out, summary, *_ = learned
    assert set(summary["models"]) == {"full", "force_only", "leg_only"}
    assert summary["models"]["leg_only"]["features"] == ["x", "y", "z"]
    assert summary["models"]["force_only"]["frames"] == ["robot"]
    on_disk = json.loads((out / "learn_summary.json").read_text())
    assert on_disk["models"]["full"]["compliant_component"] == summary["models"]["full"]["compliant_component"]
    for name in summary["models"]:
        ImpedancePolicy(load_model(out / f"{name}.npz"))


def test_resample_demo_holds_the_last_mocap_frame():
    js = np.arange(100) * 1_000_000 + 10 ** 9
    x = np.column_stack([np.arange(100.0), np.zeros(100), np.zeros(100)])
    w = np.column_stack([np.arange(100.0)] + [np.zeros(100)] * 5)
    leg_t = np.array([5, 38, 71]) * 1_000_000 + 10 ** 9
    leg = np.column_stack([np.arange(3.0)] + [np.zeros(3)] * 5 + [np.ones(3)])
    stamps, xs, ws, legs = resample_demo(js, x, js, w, leg_t, leg, rate_hz=100.0)
    assert stamps[0] == js[14] and xs[0, 0] == 14.0         # grid from the first mocap frame
    assert ws[0, 0] == pytest.approx(np.mean(np.arange(5, 15)))
    assert legs[0, 0] == 0 and legs[3, 0] == 1 and legs[-1, 0] == 2
    with pytest.raises(DatasetError):
        resample_demo(js, x, js, w, leg_t[:0], leg[:0], rate_hz=100.0)


def test_trial_metrics_windows_and_criteria():
    from lfd_nodes.eval.table_assembly import trial_metrics

    n = 1000
    thread = np.r_[np.full(600, -1.0), np.zeros(400)]
    turns = np.r_[np.zeros(600), np.linspace(0, 3, 400)]
    trace = np.r_[np.full(600, 100.0), np.full(400, 2000.0)]
    partner = np.zeros((n, 6))
    partner[500:, 2] = -8.0
    trial = {"path": "trial_000.mcap", "leg_index": 2, "thread": thread, "turns": turns,
             "events": [{"event": "screwed_home"}], "partner": partner,
             "partner_frame": np.array(["table"] * 500 + ["leg"] * 500)}
    levels = {"level": 450.0}
    gated = np.r_[np.full(600, 0.5), np.full(400, 0.01)]
    m = trial_metrics(trial, {"trace": trace, "command_mismatch_n": 0.0, "gated": gated}, levels, "assemble")
    assert m["ratio"] == pytest.approx(20.0) and m["screwed_home"] and m["captured"]
    assert m["gated_screwing"] == pytest.approx(0.01)
    assert m["trace_before_capture"] == pytest.approx(100.0) and m["stiff_before_capture"] is False
    early = trace.copy()
    early[:600] = 1500.0                          # stiff while the leg is placed over its thread
    m2 = trial_metrics(trial, {"trace": early, "command_mismatch_n": 0.0}, levels, "assemble")
    assert m2["trace_before_capture"] == pytest.approx(1500.0) and m2["stiff_before_capture"] is True
    # an unseen situation: the leg pushed and never captured; stiff while pushed = not compliant
    trial.update(thread=np.full(n, -1.0), turns=np.zeros(n), events=[])
    stiff = trial_metrics(trial, {"trace": np.r_[np.full(500, 100.0), np.full(500, 900.0)]}, levels, "centre")
    assert stiff["compliant_while_pushed"] is False and stiff["push_window_s"] == pytest.approx(0.5)
    soft = trial_metrics(trial, {"trace": np.full(n, 100.0), "gated": np.r_[np.zeros(500), np.full(500, 0.9)]},
                         levels, "tilted")
    assert soft["compliant_while_pushed"] is True and soft["ratio"] is None
    assert soft["gated_push"] == pytest.approx(0.9) and soft["gated_screwing"] is None
    assert soft["trace_before_capture"] is None and soft["stiff_before_capture"] is None
    assert soft["leg_range_m"] is None                   # no mocap in this trial dict
    # a leg thrown off the table (the pre-session-5 rig) makes the trial invalid, never compliant
    leg = np.zeros((n, 7))
    leg[:, :3] = [0.9, 0.3, 0.1]
    trial["leg"] = leg
    assert trial_metrics(trial, {"trace": np.full(n, 100.0)}, levels, "tilted")["compliant_while_pushed"] is True
    leg[-10:, :3] = [40.0, -3.0, 7.0]
    thrown = trial_metrics(trial, {"trace": np.full(n, 100.0)}, levels, "tilted")
    assert thrown["leg_in_workspace"] is False and thrown["compliant_while_pushed"] is None
    assert thrown["leg_range_m"] == pytest.approx(np.linalg.norm([40.0, -3.0, 7.0]), abs=1e-3)


def test_screw_leg_d2_reads_the_window_and_the_latest_leg_pose():
    from lfd_nodes.eval.table_assembly import trial_metrics

    class LegOnly:                       # leg-frame d² = |x - leg - offset_i|² per component
        frames, n_components = ("robot", "leg"), 3
        offsets = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [5.0, 5.0, 5.0]])

        def leg_frame_d2(self, x, leg):
            return (((x - leg[:, :3])[:, None, :] - self.offsets) ** 2).sum(axis=2)

    n = 1000
    t_ns = np.arange(n) * 1_000_000
    x = np.zeros((n, 3))
    leg = np.zeros((n // 10, 7))
    leg[:, :3] = [0.0, 0.0, -1.0]                # far from every component (d² >= 1)...
    leg[60:, :3] = [-0.1, 0.0, 0.0]              # ...until the leg frame at 600 ms: component 1 exactly
    partner = np.zeros((n, 6))
    partner[300:, 2] = -8.0
    trial = {"path": "trial_000.mcap", "leg_index": 0, "thread": np.r_[np.full(600, -1.0), np.zeros(400)],
             "turns": np.zeros(n), "events": [], "partner": partner, "t_ns": t_ns, "x": x,
             "partner_frame": np.array(["leg"] * n), "leg": leg, "leg_t": t_ns[::10]}
    levels = {"level": 450.0, "compliant": [0]}
    m = trial_metrics(trial, {"trace": np.full(n, 100.0)}, levels, "assemble", model=LegOnly())
    assert m["leg_d2_screwing"] == pytest.approx(0.0)            # stiff = [1, 2]: component 1 while screwed
    # pushed over [300, 1000) ms: 300 ms at d² 1.01 (to component 1), 400 at 0 -> median 0
    assert m["leg_d2_push"] == pytest.approx(0.0)
    # the second before the capture at 600 ms: the leg at z -1 (d² 1.01 to component 1) until it is captured
    assert m["leg_d2_before_capture"] == pytest.approx(1.01)
    assert m["leg_drop_before_capture_m"] == pytest.approx(-1.0)     # it rose 1 m to its thread
    tilted = trial_metrics(dict(trial, thread=np.full(n, -1.0)), {"trace": np.full(n, 100.0)}, levels,
                           "tilted", model=LegOnly(), screw_components=[2])
    assert tilted["leg_d2_screwing"] is None
    assert tilted["leg_d2_push"] == pytest.approx(((np.array([0.1, 0.0, 0.0]) - 5.0) ** 2).sum())
    none = trial_metrics(trial, {"trace": np.full(n, 100.0)}, levels, "assemble")   # no model: no d²
    assert none["leg_d2_screwing"] is None and none["leg_d2_push"] is None


def test_reproduction_figure_takes_the_replays_by_bag(tmp_path):
    # evaluate() passes {bag name: (trial, replay)}; the figure once iterated the keys only
    from lfd_nodes.eval.table_assembly_report import fig_reproductions

    n = 200
    trial = {"t_ns": np.arange(n) * 1_000_000, "thread": np.where(np.arange(n) > 100, 1, -1), "leg_index": 1}
    rep = {"h": np.full((n, 5), 0.2), "trace": np.linspace(10.0, 700.0, n)}
    out = fig_reproductions({"trial_000.mcap": (trial, rep), "trial_001.mcap": (trial, rep)},
                            tmp_path / "reproduction.png", "test")
    assert (tmp_path / "reproduction.png").stat().st_size > 1000 and out is not None


def test_report_targets_read_the_one_compliant_component_literally():
    from lfd_nodes.eval.table_assembly_report import targets

    def summary(n_k, soft, cowners):
        owners = {0: 0, 1: 1, 2: 2, 3: 4 if n_k == 5 else 5}
        return {"learning": {"full": {"n_components": n_k, "compliant_components": soft,
                                      "association": {"owner": owners, "compliant_owners": cowners},
                                      "recovery": {"trace_ratio_wls": 10.0, "trace_ratio_inv": 5.0}}},
                "reproduction": {}}
    six = {r["target"]: r["met"] for r in targets(summary(6, [3, 4], [3, 4]))}
    one = [t for t in six if t.startswith("EM finds ONE")][0]
    assert six[one] is False                           # two compliant components: not the thesis's
    assert six[[t for t in six if t.startswith("EM ties")][0]] is True
    five = {r["target"]: r["met"] for r in targets(summary(5, [3], [3]))}
    assert five[one] is True


def test_unseen_scene_figure_needs_an_unseen_trial(tmp_path):
    from lfd_nodes.eval.table_assembly_report import fig_unseen_scene

    trial = {"scenario": "assemble", "path": str(tmp_path / "trial_000.mcap")}
    assert fig_unseen_scene({"full": {"_replays": {"trial_000.mcap": (trial, {})}}}, tmp_path / "u.png") is None
    assert fig_unseen_scene({}, tmp_path / "u.png") is None


def test_the_covariance_floor_is_per_block_and_refuses_a_bad_sigma():
    from lfd_nodes.jobs.learn_table import POSITION_FLOOR_M2, covariance_floor
    from lfd_nodes.learning.errors import LearningError

    floor = covariance_floor(2, wrench_floor_nm=0.2)
    np.testing.assert_allclose(floor, [POSITION_FLOOR_M2] * 3 + [0.04, 0.04])
    np.testing.assert_allclose(covariance_floor(0), [POSITION_FLOOR_M2] * 3)      # leg_only: positions only
    np.testing.assert_allclose(covariance_floor(2, wrench_floor_nm=0.0), [POSITION_FLOOR_M2] * 5)
    for bad in (-0.1, float("nan")):
        with pytest.raises(LearningError, match="wrench floor"):
            covariance_floor(2, wrench_floor_nm=bad)


def test_report_only_names_what_it_needs(tmp_path, capsys):
    from lfd_nodes.jobs.table_assembly import main

    assert main(["--report-only", "--results", str(tmp_path)]) == 2
    assert "--dataset and --models" in capsys.readouterr().err
    assert main(["--report-only", "--dataset", str(tmp_path / "none"), "--models", str(tmp_path),
                 "--results", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "not found" in err and str(tmp_path / "none") in err and "learn_summary.json" in err
    # everything there but the previous summary is cut: named, nothing overwritten
    (tmp_path / "ds").mkdir()
    (tmp_path / "learn_summary.json").write_text("{}")
    (tmp_path / "trials").mkdir()
    for bad in ('{"runs": [1, 2', '{"leg_gate": "abc"}', "[1, 2]"):
        (tmp_path / "summary.json").write_text(bad)
        assert main(["--report-only", "--dataset", str(tmp_path / "ds"), "--models", str(tmp_path),
                     "--results", str(tmp_path)]) == 1
        err = capsys.readouterr().err
        assert "summary.json cannot be read" in err and "move it away" in err, err
        assert (tmp_path / "summary.json").read_text() == bad


def test_rig_sh_gives_a_table_graph_the_jobs_lockstep_inputs_and_start_waits():
    # scripts/rig.sh table_assembly: the sim waits for what the started nodes write and for every
    # reader of what it publishes (with `auto` a controller still loading its model was ignored)
    import json

    from lfd_nodes.jobs.rig import DEFAULT_NODES, lockstep_params
    from lfd_nodes.jobs.table_assembly import _wait_topics

    live = lockstep_params("table_assembly", ["sim", "ft_filter", "partner", "controller"],
                           {"partner": {"role": "reproduction"}})
    assert json.loads(live.pop("lockstep_inputs")) == ["wrench_command", "partner_wrench"]
    assert json.loads(live.pop("wait_for_topics")) == {"task/leg": 1, "task/assembly": 1, "ft_sensor/raw": 1,
                                                       "ft_sensor/compensated": 1, "mocap/leg": 1}
    assert live == {"wait_for_commands": True, "wait_for_subscribers": 3, "wait_for_episode_subscribers": 3}
    demo = lockstep_params("table_assembly", DEFAULT_NODES["table_assembly"], {})   # with the recorder
    assert json.loads(demo["lockstep_inputs"]) == ["partner_wrench", "teacher_wrench"]
    assert demo["wait_for_topics"] == _wait_topics(controller=False)
    # the jobs' own waits, as they were written out before start_waits derived them
    assert json.loads(_wait_topics(controller=False)) == {"task/leg": 2, "task/assembly": 2, "ft_sensor/raw": 2,
                                                          "ft_sensor/compensated": 1, "mocap/leg": 1}
    assert json.loads(_wait_topics(controller=True)) == {"task/leg": 2, "task/assembly": 2, "ft_sensor/raw": 1,
                                                         "ft_sensor/compensated": 2, "mocap/leg": 2}
    assert lockstep_params("ball_in_box", ["sim", "ft_filter", "haptic"], {}) == {}
    assert lockstep_params("table_assembly", ["sim", "controller"], {"sim": {"lockstep_inputs": "auto"}}) == {}
