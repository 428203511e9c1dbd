"""evaluate_ball_in_box reuses a method's trials only for the same plan, dataset and model parameters."""
from lfd_nodes.jobs.evaluate_ball_in_box import _reuse_key
from test_gmra_policy import example_spec, save_example


def test_reuse_key_follows_the_model_parameters_not_the_provenance(tmp_path):
    plan = {"seed": 5000, "cap_s": 15.0, "labels": ["p1"]}
    a = save_example(tmp_path / "a.npz", provenance={"git_sha": "aaaa"})
    b = save_example(tmp_path / "b.npz", provenance={"git_sha": "bbbb"})      # same model, other commit
    key = _reuse_key("hmm_bic", plan, tmp_path, a)
    assert key == _reuse_key("hmm_bic", plan, tmp_path, b)
    assert key != _reuse_key("hmm_bic", dict(plan, cap_s=20.0), tmp_path, a)     # another plan
    assert key != _reuse_key("hmm_bic", plan, tmp_path / "other", a)             # another dataset
    spec = example_spec(learning_rate_hz=50.0)
    c = save_example(tmp_path / "c.npz", spec=spec)                              # another header key
    assert key != _reuse_key("hmm_bic", plan, tmp_path, c)
    assert "model_parameters_sha256" not in _reuse_key("rules", plan, tmp_path, None)


def test_trial_graphs_start_longest_expected_first():
    from lfd_nodes.eval.methods import METHODS
    from lfd_nodes.jobs.evaluate_ball_in_box import launch_order

    order = launch_order(METHODS)
    assert sorted(order) == sorted(METHODS)                  # nothing dropped, nothing run twice
    assert order[0] == "random" and order[-1] == "hmm_2"     # the one that runs to the cap goes first
    assert launch_order(("hmm_bic", "teacher")) == ["teacher", "hmm_bic"]
    assert launch_order(("new_method", "hmm_bic")) == ["hmm_bic", "new_method"]   # unknown: last


def test_the_cli_names_a_bad_range_and_an_interrupt_without_a_traceback(tmp_path, monkeypatch, capsys):
    from lfd_nodes.jobs import evaluate_ball_in_box as ev

    assert ev.main([str(tmp_path), "--states", "10:2"]) == 2
    assert "--states: states '10:2' is not a range 'MIN:MAX'" in capsys.readouterr().err

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ev, "run_evaluation", interrupted)
    (tmp_path / "demo_000.mcap").write_bytes(b"")   # main names a dataset folder without bags first
    assert ev.main([str(tmp_path), "--results", str(tmp_path / "r")]) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "trial graphs were stopped" in err and str(tmp_path / "r" / "trials") in err


def test_one_command_starts_a_methods_trial_graph_for_the_job_and_the_bench(tmp_path):
    import sys

    from lfd_nodes.eval.trials import trials_command

    base = [sys.executable, "-m", "lfd_nodes.eval.trials", "--method", "rules", "--out", str(tmp_path / "o"),
            "--plan", str(tmp_path / "p.json")]
    assert trials_command("rules", tmp_path / "o", tmp_path / "p.json") == base
    assert trials_command("hmm_bic", tmp_path / "o", tmp_path / "p.json", tmp_path / "m.npz")[-2:] == \
        ["--model", str(tmp_path / "m.npz")]
