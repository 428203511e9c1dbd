"""Model files: round trips and every way a file can be wrong."""

import json
import zipfile

import numpy as np
import pytest

from lfd_nodes.learning.errors import ModelFileError
from lfd_nodes.learning.gmm import GaussianMixture
from lfd_nodes.learning.hmm import GaussianHMM
from lfd_nodes.learning.model_io import FORMAT_VERSION, load_model, read_header, save_model
from lfd_nodes.learning.phmm import ParametricHMM


def _data(seed=0):
    rng = np.random.default_rng(seed)
    X = np.vstack([rng.normal(0, 1, (60, 3)), rng.normal(5, 1, (60, 3))])
    return X, np.array([50, 70])


@pytest.fixture(scope="module")
def hmm():
    X, lengths = _data()
    return GaussianHMM(n_states=2, random_state=0, max_iter=10).fit(X, lengths)


def _rewrite(src, dst, mutate):
    """Copy an npz, letting ``mutate(dict)`` change its entries (header as dict)."""
    with np.load(src, allow_pickle=False) as npz:
        entries = {n: npz[n] for n in npz.files}
    header = json.loads(entries["__header__"].tobytes().decode())
    mutate(header, entries)
    entries["__header__"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(dst, **entries)
    return dst


@pytest.mark.parametrize("kind", ["hmm", "gmm", "phmm"])
def test_round_trip(tmp_path, hmm, kind):
    X, lengths = _data()
    if kind == "hmm":
        model, score = hmm, lambda m: m.score(X, lengths)
    elif kind == "gmm":
        model = GaussianMixture(n_components=2, random_state=0).fit(X)
        score = lambda m: m.score(X)  # noqa: E731
    else:
        thetas = np.array([[0.0], [1.0]])
        model = ParametricHMM(n_states=2, random_state=0, max_iter=5).fit(X, thetas, lengths)
        score = lambda m: m.score(X, thetas, lengths)  # noqa: E731
    extra = {"features": ["Fx", "Ty", "Tx"], "learning_rate_hz": 100.0, "provenance": {"git": "abc"}}
    path = save_model(tmp_path / "m.npz", model, header_extra=extra)
    loaded = load_model(path)
    assert type(loaded) is type(model)
    assert loaded.get_params() == model.get_params()
    for name in model._fitted_attrs:
        np.testing.assert_array_equal(getattr(loaded, name), getattr(model, name))
    assert score(loaded) == score(model)
    assert loaded.header_extra_ == extra
    header = read_header(path)
    assert header["format"] == "lfd_nodes.model" and header["format_version"] == FORMAT_VERSION
    # no pickles anywhere
    with np.load(path, allow_pickle=False) as npz:
        assert all(npz[n].dtype != object for n in npz.files)


def test_wrong_version(tmp_path, hmm):
    path = save_model(tmp_path / "m.npz", hmm)
    bad = _rewrite(path, tmp_path / "v2.npz", lambda h, e: h.update(format_version=2))
    with pytest.raises(ModelFileError, match=r"v2\.npz.*format_version 2"):
        load_model(bad)


def test_unknown_kind_and_format(tmp_path, hmm):
    path = save_model(tmp_path / "m.npz", hmm)
    with pytest.raises(ModelFileError, match="unknown model kind 'Banana'"):
        load_model(_rewrite(path, tmp_path / "k.npz", lambda h, e: h.update(kind="Banana")))
    with pytest.raises(ModelFileError, match="format"):
        load_model(_rewrite(path, tmp_path / "f.npz", lambda h, e: h.update(format="other")))


def test_wrong_shape(tmp_path, hmm):
    path = save_model(tmp_path / "m.npz", hmm)

    def shrink(h, e):  # consistent header, inconsistent model: means_ with D=2, covars_ D=3
        e["means_"] = e["means_"][:, :2]
        h["arrays"]["means_"]["shape"] = [2, 2]

    with pytest.raises(ModelFileError, match=r"s\.npz.*covars_.*D=2 elsewhere"):
        load_model(_rewrite(path, tmp_path / "s.npz", shrink))

    def lie(h, e):  # header and array disagree
        h["arrays"]["transmat_"]["shape"] = [3, 3]

    with pytest.raises(ModelFileError, match="transmat_.*header says"):
        load_model(_rewrite(path, tmp_path / "l.npz", lie))

    def drop(h, e):
        del e["covars_"]

    with pytest.raises(ModelFileError, match="covars_.*missing"):
        load_model(_rewrite(path, tmp_path / "d.npz", drop))


def test_truncated_corrupt_and_missing(tmp_path, hmm):
    path = save_model(tmp_path / "m.npz", hmm)
    raw = path.read_bytes()
    for n in (0, 10, len(raw) // 2, len(raw) - 30):
        cut = tmp_path / f"cut{n}.npz"
        cut.write_bytes(raw[:n])
        with pytest.raises(ModelFileError, match=f"cut{n}"):
            load_model(cut)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all" * 10)
    with pytest.raises(ModelFileError, match="junk.npz: not a model file") as info:
        load_model(junk)
    assert "pickle" not in str(info.value)        # never a hint to unpickle an unknown file
    # valid zip, garbage header bytes
    with pytest.raises(ModelFileError, match="corrupt header"):
        def garble(h, e):
            pass
        g = _rewrite(path, tmp_path / "g.npz", garble)
        with np.load(g) as npz:
            entries = {n: npz[n] for n in npz.files}
        entries["__header__"] = np.frombuffer(b"\xff\xfe{", dtype=np.uint8)
        np.savez(g, **entries)
        load_model(g)
    with pytest.raises(ModelFileError, match="no such model file"):
        load_model(tmp_path / "absent.npz")
    with pytest.raises(ModelFileError, match="'arrays' must map each array's name"):
        load_model(_rewrite(path, tmp_path / "arr.npz", lambda h, e: h.__setitem__("arrays", ["x"])))
    with pytest.raises(ModelFileError, match="the header's params lack 'n_states'"):
        load_model(_rewrite(path, tmp_path / "par.npz", lambda h, e: h.__setitem__("params", {})))
    plain = tmp_path / "plain.npz"
    np.savez(plain, a=np.zeros(3))
    with pytest.raises(ModelFileError, match="not an lfd_nodes model"):
        load_model(plain)


def test_invalid_values_rejected(tmp_path, hmm):
    path = save_model(tmp_path / "m.npz", hmm)

    def unnormalised(h, e):
        e["transmat_"] = e["transmat_"] * 2

    with pytest.raises(ModelFileError, match="sum to 1"):
        load_model(_rewrite(path, tmp_path / "u.npz", unnormalised))


def test_save_is_atomic_and_rejects_unserialisable_extra(tmp_path, hmm):
    from lfd_nodes.learning.errors import LearningError
    with pytest.raises(LearningError, match="JSON"):
        save_model(tmp_path / "x.npz", hmm, header_extra={"bad": object()})
    assert list(tmp_path.iterdir()) == []
    assert zipfile.is_zipfile(save_model(tmp_path / "ok.npz", hmm))
