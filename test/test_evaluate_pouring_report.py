"""The pouring report's HMM first-state section (issue 6): per trial d², inside/outside, volume; re-render."""
import json

import numpy as np

from lfd_nodes.jobs import evaluate_pouring as ep


def _summary():
    trials = {"hmm": [
        {"set": "query", "bottle": "1l", "fill_ml": 1000.0, "poured_ml": 101.0, "hmm_first_state_d2": 3.0},
        {"set": "inside", "bottle": "1l", "fill_ml": 950.0, "poured_ml": 150.0, "hmm_first_state_d2": 1.0},
        {"set": "outside", "bottle": "1l", "fill_ml": 500.0, "poured_ml": 0.0, "hmm_first_state_d2": 20.25},
        {"set": "bottle_1.5l", "bottle": "1.5l", "fill_ml": 1500.0, "poured_ml": 10.0, "hmm_first_state_d2": None},
    ], "phmm": []}
    return {"command": "test", "git_sha": "x", "dataset": "d", "cap_s": 1.0, "trial_seed": 1,
            "learning": {"first_state_d2_limit": 9.49, "first_state_dim": 4, "hmm_first_state": 0,
                         "selected": ["Tx"], "mi_table": {"inputs": ["Tx"], "mi": [[0.1]]}, "mifs_steps": [],
                         "hmm_states": 2, "phmm_states": 2,
                         "theta": {"components": ["Fz", "Tx"], "correlation": 1.0, "design_condition_number": 1.0,
                                   "ridge": 0.1, "rest_s": 0.3}},
            "teacher": {"stats": {"n": 1}, "executions": []}, "trials": trials, "stats": {}, "targets": [],
            "timing_s": {"learn": 0, "trials": 0, "total": 0}, "notes": [], "figures": {}}


def test_rest_load_map_and_state_bands_in_physical_units():
    from lfd_nodes.eval.pouring import rest_load_map, state_bands
    from lfd_nodes.learning.hmm import GaussianHMM

    # Tx at rest falls by 0.07 N m per 100 ml: ml = -1428.57 Tx
    thetas = [[-9.8, -0.70], [-8.8, -0.63], [-7.8, -0.56]]
    lm = rest_load_map(thetas, ["Fz", "Tx"], [1000.0, 900.0, 800.0], ["Tx", "Ty"])
    assert lm[0] == "Tx" and abs(lm[1] + 1428.571) < 0.01 and abs(lm[2]) < 1e-6
    assert rest_load_map(thetas, ["Fz", "Tx"], [1000.0, 900.0, 800.0], ["Fz"])[0] == "Fz"
    assert rest_load_map(thetas, ["Fz", "Tx"], [1000.0, 900.0, 800.0], ["Ty"]) is None     # no load selected
    assert rest_load_map(thetas[:1], ["Fz", "Tx"], [1000.0], ["Tx"]) is None               # one drink: no line
    m = GaussianHMM(n_states=2)
    m.startprob_ = np.array([1.0, 0.0])
    m.transmat_ = np.array([[0.8, 0.2], [0.0, 1.0]])
    m.means_ = np.array([[0.0, 0.0, 0.0], [1.0, -1.0, 2.0]])          # standardised
    m.covars_ = np.stack([np.eye(3), 0.25 * np.eye(3)])
    m.header_extra_ = {"features": {"selected": ["Tx", "Ty"], "joints": ["joint_6"]}, "learning_rate_hz": 5.0,
                       "scaling": {"mean": [-0.63, 0.0, 0.1], "scale": [0.07, 0.01, 0.5]}}
    b = state_bands(m, lm)
    assert b[0]["stay_s"] == 1.0 and b[1]["stay_s"] is None        # 1 / (1 - 0.8) steps at 5 Hz; absorbing
    assert b[0]["wrench"]["Tx"] == [-0.63, 0.07] and b[1]["wrench"]["Ty"] == [-0.01, 0.005]
    assert b[0]["load_ml"] == [900.0, 100.0] and b[1]["load_ml"] == [800.0, 50.0]
    assert b[1]["joints_deg"]["joint_6"] == round(np.degrees(1.1), 1)
    assert "load_ml" not in state_bands(m)[0]


def test_state_table_and_entries_in_the_report():
    s = _summary()
    s["trials"]["hmm"][0]["state_entries"] = {"entries": [{"state": 1, "t_s": 0.8, "poured_ml": 0.0},
                                                          {"state": 3, "t_s": 4.0, "poured_ml": 12.5}], "changes": 4}
    s["learning"]["hmm_state_bands"] = [
        {"state": 1, "stay_s": 0.74, "wrench": {"Tx": [-0.59, 0.08]}, "joints_deg": {"joint_6": 3.7},
         "load_ml": [852.3, 112.9]},
        {"state": 2, "stay_s": None, "wrench": {"Tx": [-0.51, 0.07]}, "joints_deg": {"joint_6": 7.0},
         "load_ml": [737.4, 109.3]}]
    s["learning"]["load_map"] = {"component": "Tx", "slope_ml": -1444.26, "intercept_ml": -0.97}
    text = "\n".join(ep.first_state_lines(s))
    assert "| yes | 1 (0) → 3 (12.5) | 4 |" in text and sum(r.endswith("| - | - |") for r in text.splitlines()) == 3   # the others have none
    bands = "\n".join(ep.state_band_lines(s))
    assert "| 1 | 0.74 | 852 ± 113 | -0.5900 ± 0.0800 | 3.7 |" in bands
    assert "| 2 | absorbing | 737 ± 109 |" in bands and "= -1444.3 · Tx -1.0" in bands
    assert ep.state_band_lines(_summary()) == []


def test_first_state_rows_sorted_and_classified():
    rows = ep.first_state_rows(_summary())
    assert [r["fill_ml"] for r in rows] == [950.0, 1000.0, 500.0, 1500.0]    # nearest first, no distance last
    assert [r["inside"] for r in rows] == [True, True, False, None]
    assert rows[2]["d"] == 4.5 and rows[0]["error_ml"] == 50.0
    assert [r["within_15"] for r in rows] == [False, True, False, False]


def test_first_state_lines_state_the_outcome():
    text = "\n".join(ep.first_state_lines(_summary()))
    assert "| 20.25 | 4.5 | no | outside | 1l | 500 | 0.0 | -100.0 | no | - | - |" in text
    assert "Inside the first state: 1/2 within ±15 ml" in text and "outside it: 0/1" in text
    assert "is not shown" in text       # one inside trial missed: the claim is not met


def test_rerender_writes_section_and_figure(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps(_summary()))
    report = ep.rerender_report(tmp_path).read_text()
    assert "## HMM: where its first state covers the start" in report and "![first state](first_state.png)" in report
    # no models or bags here: the state analysis is a note, not an error, and is not tried again
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["learning"]["hmm_state_bands"] is None and all(o["state_entries"] is None for o in s["trials"]["hmm"])
    assert any("no HMM state table" in n for n in s["notes"]) and "### The HMM's states" not in report
    ep.rerender_report(tmp_path)
    assert json.loads((tmp_path / "summary.json").read_text())["notes"] == s["notes"]
    assert (tmp_path / "first_state.png").stat().st_size > 1000
    assert json.loads((tmp_path / "summary.json").read_text())["figures"]["first_state"] == "first_state.png"


def test_rerender_keeps_what_it_cannot_recompute_and_names_a_bad_folder(tmp_path, capsys):
    # a state table computed before is never replaced by nothing when the models are now unreadable;
    # a missing or cut summary.json is one line naming it, not a traceback
    s = _summary()
    band = {"state": 1, "stay_s": 0.73, "wrench": {"Tx": [-0.5911, 0.0784], "Ty": [-0.0022, 0.0048],
            "Fx": [-0.0119, 0.0321]}, "joints_deg": {"joint_6": 3.6}, "load_ml": [852.7, 113.2]}
    s["learning"]["hmm_state_bands"] = [band]
    s["learning"]["load_map"] = {"component": "Tx", "slope_ml": -1444.3, "intercept_ml": -1.0}
    (tmp_path / "summary.json").write_text(json.dumps(s))
    (tmp_path / "models").mkdir()
    for m in ("hmm", "phmm"):
        (tmp_path / "models" / f"{m}.npz").write_bytes(b"cut")
    ep.rerender_report(tmp_path)
    after = json.loads((tmp_path / "summary.json").read_text())
    assert after["learning"]["hmm_state_bands"] == [band]
    assert after["learning"]["load_map"]["slope_ml"] == -1444.3
    assert any("no HMM state table" in n for n in after["notes"])
    assert not list(tmp_path.glob(".summary.json.partial-*"))
    assert ep.main(["--report-only", "--results", str(tmp_path / "nowhere")]) == 1
    assert "nowhere/summary.json: no such file" in capsys.readouterr().err
    (tmp_path / "summary.json").write_text('{"trials": {')
    assert ep.main(["--report-only", "--results", str(tmp_path)]) == 1
    assert "summary.json: not a pouring summary (JSONDecodeError" in capsys.readouterr().err
    for bad in ('{"trials": {}, "learning": {}}', "[1, 2]"):        # no teacher; not an object
        (tmp_path / "summary.json").write_text(bad)
        assert ep.main(["--report-only", "--results", str(tmp_path)]) == 1
        assert "summary.json: not a pouring summary" in capsys.readouterr().err
