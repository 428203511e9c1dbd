import numpy as np
import pytest

from lfd_nodes.eval.aliasing import aliasing_statistic


def _demo(rng, n, phase_flip):
    t = np.linspace(0, 1, n)
    X = np.zeros((n, 6))
    X[:, 3] = np.sin(2 * np.pi * t) * 0.05
    X[:, 4] = np.cos(2 * np.pi * t) * 0.05
    Y = np.zeros((n, 6))
    Y[:, 5] = (1.0 if not phase_flip else -1.0) * 0.3  # same inputs, opposite action
    return X + rng.normal(0, 1e-4, X.shape), Y


def test_aliasing_detects_same_input_different_action():
    rng = np.random.default_rng(0)
    (x0, y0), (x1, y1) = _demo(rng, 500, False), _demo(rng, 500, True)
    r = aliasing_statistic(np.vstack([x0, x1]), np.vstack([y0, y1]), [500, 500], sigma=1e-3)
    assert r.n_pairs > 100 and r.fraction > 0.99
    assert r.baseline_fraction > 0.99       # every cross-demonstration pair differs here


def test_no_aliasing_when_action_is_a_function_of_input():
    rng = np.random.default_rng(1)
    (x0, y0), (x1, y1) = _demo(rng, 500, False), _demo(rng, 500, False)
    r = aliasing_statistic(np.vstack([x0, x1]), np.vstack([y0, y1]), [500, 500], sigma=1e-3)
    assert r.n_pairs > 100 and r.fraction == 0.0
    assert r.baseline_fraction == 0.0   # every command is the same here


def test_pairs_within_one_demo_do_not_count_and_bad_input_is_rejected():
    rng = np.random.default_rng(2)
    x, y = _demo(rng, 300, False)
    y[150:] *= -1  # aliasing inside one demonstration only
    r = aliasing_statistic(x, y, [300], sigma=1e-3)
    assert r.n_pairs == 0
    with pytest.raises(ValueError):
        aliasing_statistic(x, y, [299], sigma=1e-3)
    x[0, 3] = np.nan
    with pytest.raises(ValueError):
        aliasing_statistic(x, y, [300], sigma=1e-3)


def test_the_command_prints_a_row_per_delta_and_names_a_missing_folder(tmp_path, capsys):
    # the shell form the README names, on a recorded-format dataset whose phases P0 and P3 feel the
    # same and call for different commands (test_learn's dataset): aliased pairs are found, and a
    # larger delta can only lower the fraction
    from test_learn import write_phase_dataset
    from lfd_nodes.eval.aliasing import dataset_aliasing, main

    folder = write_phase_dataset(tmp_path / "run0")
    assert main([str(folder), "--delta", "0.05", "5"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [line.split(" | ") for line in out[2:]]
    assert [r[0] for r in rows] == ["0.05", "5"]
    small, large = (float(r[1]) for r in rows)
    r_small, r_large = dataset_aliasing(folder, deltas=(0.05, 5.0))
    assert r_small.n_pairs > 0 and small == round(r_small.fraction, 3) and large <= small
    assert main([str(tmp_path / "none")]) == 1
    assert "none" in capsys.readouterr().err
