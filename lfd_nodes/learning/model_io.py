"""Model files without pickles (DESIGN.md §4, "Models").

A model file is one ``.npz`` written by :func:`numpy.savez` and read with
``allow_pickle=False``. Besides the model's arrays it holds one entry,
``__header__``, a uint8 array with UTF-8 JSON (kept inside the npz rather
than in a sidecar so that the file can never be separated from its header)::

    {"format": "lfd_nodes.model", "format_version": 1, "kind": "GaussianHMM",
     "params": {...hyperparameters and fitted scalars...},
     "arrays": {"means_": {"shape": [5, 9], "dtype": "float64"}, ...},
     "extra": {...header_extra: features, scaling, learning_rate_hz, provenance...}}

Each estimator class implements::

    def _to_arrays(self) -> tuple[dict, dict[str, np.ndarray]]   # (params, arrays)
    @classmethod
    def _from_arrays(cls, params: dict, arrays: dict) -> "Estimator"

and is registered by kind with :func:`register_model` (a class decorator).
``_from_arrays`` may call :func:`check_shapes` and may raise any
:class:`LearningError`; :func:`load_model` turns it into a
:class:`ModelFileError` naming the file.
"""

from __future__ import annotations

import importlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from .errors import LearningError, ModelFileError

FORMAT = "lfd_nodes.model"
FORMAT_VERSION = 1
_HEADER_KEY = "__header__"

#: kind -> estimator class; filled by :func:`register_model`.
MODEL_KINDS: dict[str, type] = {}

# Modules whose import registers estimator kinds; imported lazily by load_model
# so that this module never imports an estimator (no import cycles).
_ESTIMATOR_MODULES = ("gmm", "hmm", "phmm", "pgmm", "gmr", "lwr", "stiffness",
                      # model kinds defined beside the policy that runs them
                      "lfd_nodes.control.impedance_policy")


def register_model(cls=None, *, kind: str | None = None):
    """Class decorator registering an estimator under ``kind`` (default: class name).

    Examples
    --------
    >>> @register_model
    ... class GaussianHMM: ...
    """

    def wrap(c):
        name = kind or c.__name__
        if not (hasattr(c, "_to_arrays") and hasattr(c, "_from_arrays")):
            raise TypeError(f"{c.__name__} must define _to_arrays and _from_arrays to be saved")
        MODEL_KINDS[name] = c
        c._model_kind = name
        return c

    return wrap(cls) if cls is not None else wrap


def _import_estimators() -> None:
    for mod in _ESTIMATOR_MODULES:
        name = mod if "." in mod else f"{__package__}.{mod}"
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise


def check_shapes(arrays: dict, spec: dict[str, tuple]) -> dict[str, int]:
    """Check array presence and shapes against a symbolic spec.

    Parameters
    ----------
    arrays : dict of str to ndarray
    spec : dict of str to tuple
        Expected shape per array name; each entry is an int (exact) or a str
        (a dimension that must agree everywhere it appears), e.g.
        ``{"means_": ("K", "D"), "covars_": ("K", "D", "D")}``.

    Returns
    -------
    dims : dict of str to int
        The resolved symbolic dimensions.

    Raises
    ------
    LearningError
        Naming the missing array or the inconsistent dimension.
    """
    dims: dict[str, int] = {}
    for name, shape in spec.items():
        if name not in arrays:
            raise LearningError(f"array {name!r} is missing")
        actual = np.shape(arrays[name])
        if len(actual) != len(shape):
            raise LearningError(f"array {name!r} has shape {actual}, expected {len(shape)} dimensions {shape}")
        for axis, (want, got) in enumerate(zip(shape, actual)):
            if isinstance(want, str):
                if dims.setdefault(want, got) != got:
                    raise LearningError(
                        f"array {name!r} has shape {actual}: axis {axis} ({want}) is {got}, "
                        f"but {want}={dims[want]} elsewhere"
                    )
            elif want != got:
                raise LearningError(f"array {name!r} has shape {actual}, axis {axis} should be {want}")
    return dims


def save_model(path, model, *, header_extra: dict | None = None) -> Path:
    """Write ``model`` to ``path`` (an ``.npz``), atomically.

    Parameters
    ----------
    path : str or os.PathLike
        Destination; ``.npz`` is appended by numpy if missing, so pass it.
    model : registered estimator
        Fitted model implementing ``_to_arrays``.
    header_extra : dict, optional
        JSON-serialisable facts stored under ``"extra"`` (selected features,
        scaling, ``learning_rate_hz``, training facts, provenance).

    Returns
    -------
    path : pathlib.Path
    """
    path = Path(path)
    kind = getattr(type(model), "_model_kind", None)
    if kind is None or MODEL_KINDS.get(kind) is not type(model):
        raise LearningError(f"{type(model).__name__} is not a registered model kind")
    params, arrays = model._to_arrays()
    arrays = {name: np.asarray(a) for name, a in arrays.items()}
    for name, a in arrays.items():
        if a.dtype.hasobject or name == _HEADER_KEY:
            raise LearningError(f"array {name!r} cannot be stored (object dtype or reserved name)")
    header = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "params": params,
        "arrays": {n: {"shape": list(a.shape), "dtype": a.dtype.str} for n, a in arrays.items()},
        "extra": header_extra or {},
    }
    try:
        text = json.dumps(header, allow_nan=True, sort_keys=True)
    except TypeError as exc:
        raise LearningError(f"model header is not JSON-serialisable: {exc}") from None
    blob = np.frombuffer(text.encode("utf-8"), dtype=np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, **{_HEADER_KEY: blob}, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def read_header(path) -> dict:
    """Return the validated JSON header of a model file without building the model."""
    return _read(path)[0]


def _read(path):
    path = Path(path)
    if path.is_file() and not zipfile.is_zipfile(path):
        # np.load would take a non-zip file for a pickle and suggest allow_pickle: never for a model file
        raise ModelFileError(f"{path}: not a model file (not an .npz archive: cut short, or another kind of file)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            if _HEADER_KEY not in npz.files:
                raise ModelFileError(f"{path}: not an lfd_nodes model file (no {_HEADER_KEY} entry)")
            raw = npz[_HEADER_KEY]
            arrays = {n: npz[n] for n in npz.files if n != _HEADER_KEY}
    except ModelFileError:
        raise
    except FileNotFoundError:
        raise ModelFileError(f"{path}: no such model file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise ModelFileError(f"{path}: unreadable or truncated model file ({exc})") from None
    try:
        header = json.loads(raw.astype(np.uint8).tobytes().decode("utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{path}: corrupt header ({exc})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ModelFileError(f"{path}: format is {header.get('format') if isinstance(header, dict) else header!r}, expected {FORMAT!r}")
    if header.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(
            f"{path}: format_version {header.get('format_version')!r} is not supported "
            f"(this software reads version {FORMAT_VERSION})"
        )
    declared = header.get("arrays", {})
    if not isinstance(declared, dict) or not all(isinstance(i, dict) for i in declared.values()):
        raise ModelFileError(f"{path}: corrupt header: 'arrays' must map each array's name to its shape and dtype")
    for name, info in declared.items():
        if name not in arrays:
            raise ModelFileError(f"{path}: array {name!r} declared in the header is missing")
        if list(arrays[name].shape) != list(info.get("shape", [])):
            raise ModelFileError(
                f"{path}: array {name!r} has shape {arrays[name].shape}, header says {tuple(info['shape'])}"
            )
        if arrays[name].dtype.str != info.get("dtype"):
            raise ModelFileError(f"{path}: array {name!r} has dtype {arrays[name].dtype}, header says {info.get('dtype')}")
    for name in arrays:
        if name not in declared:
            raise ModelFileError(f"{path}: array {name!r} is not declared in the header")
        a = arrays[name]
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            bad = np.argwhere(~np.isfinite(a))[0].tolist()
            raise ModelFileError(f"{path}: array {name!r} has a non-finite value at index {bad}; "
                                 "a model with NaN or inf parameters is never used")
    return header, arrays


def load_model(path):
    """Load a model written by :func:`save_model`.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    model : estimator
        A fitted estimator of the kind named in the header. The header's
        ``extra`` dict is attached as ``model.header_extra_``.

    Raises
    ------
    ModelFileError
        If the file is missing, truncated or corrupt, of another format
        version, of an unknown kind, or has missing/misshapen arrays; the
        message names the file and the problem.
    """
    header, arrays = _read(path)
    kind = header.get("kind")
    if kind not in MODEL_KINDS:
        _import_estimators()
    cls = MODEL_KINDS.get(kind)
    if cls is None:
        raise ModelFileError(f"{path}: unknown model kind {kind!r} (known: {sorted(MODEL_KINDS)})")
    try:
        model = cls._from_arrays(dict(header.get("params", {})), arrays)
    except KeyError as exc:
        raise ModelFileError(f"{path}: invalid {kind} model: the header's params lack {exc}") from None
    except (LearningError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{path}: invalid {kind} model: {exc}") from None
    model.header_extra_ = header.get("extra", {})
    return model
