"""The pouring report's HMM first-state section (issue 6): per trial d², inside/outside, volume; re-render."""
import json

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


def test_first_state_rows_sorted_and_classified():
    rows = ep.first_state_rows(_summary())
    assert [r["fill_ml"] for r in rows] == [950.0, 1000.0, 500.0, 1500.0]    # nearest first, no distance last
    assert [r["inside"] for r in rows] == [True, True, False, None]
    assert rows[2]["d"] == 4.5 and rows[0]["error_ml"] == 50.0
    assert [r["within_15"] for r in rows] == [False, True, False, False]


def test_first_state_lines_state_the_outcome():
    text = "\n".join(ep.first_state_lines(_summary()))
    assert "| 20.25 | 4.5 | no | outside | 1l | 500 | 0.0 | -100.0 | no |" in text
    assert "Inside the first state: 1/2 within ±15 ml" in text and "outside it: 0/1" in text
    assert "is not shown" in text       # one inside trial missed: the claim is not met


def test_rerender_writes_section_and_figure(tmp_path):
    (tmp_path / "summary.json").write_text(json.dumps(_summary()))
    report = ep.rerender_report(tmp_path).read_text()
    assert "## HMM: where its first state covers the start" in report and "![first state](first_state.png)" in report
    assert (tmp_path / "first_state.png").stat().st_size > 1000
    assert json.loads((tmp_path / "summary.json").read_text())["figures"]["first_state"] == "first_state.png"
