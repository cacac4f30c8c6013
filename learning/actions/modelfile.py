"""The saved HMMClassifier: `model.json` + `arrays.npz`, format `pad.hmm-classifier/2`.

JSON and npz only (a model file must never be able to run code). `model.json` holds the
format, the full configuration, how it was chosen (`selection`: CV accuracy, folds, the
settings tried; null when every setting was given), labels, channel count, the resampling
factor, thresholds, temperature, the trainer's rest posture (or null) and `members`: the
sub-folders (`member2/`, ...) holding the further models of a model average, each a model
folder of its own. `arrays.npz` holds mean, scale, the codebook (centres,
radius) and per model `m<i>_startprob`, `m<i>_transmat` and `m<i>_emission` or
`m<i>_means`/`m<i>_covars` ((S,d) diagonal, (S,d,d) full). Format /1 (diagonal Gaussians
saved as `m<i>_variances`, no covariance/standardise/resample settings) is still read.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from domains.files import write_atomic
from learning.actions.em import StateModel
from learning.actions.hmm import HMMClassifier, ModelFileError

FORMAT = "pad.hmm-classifier/2"
READS = ("pad.hmm-classifier/1", FORMAT)
#: What format /1 models were, in the settings /2 names.
_V1_SETTINGS = {"covariance": "diag", "standardise": "global", "resample": 0, "paths": 1}


def save_model(clf: HMMClassifier, d: Path) -> Path:
    """Write `clf` (trained) into folder `d`, atomically file by file."""
    arrays: dict[str, np.ndarray] = {"mean": clf.mean, "scale": clf.scale}
    if clf.centers is not None and clf.radius is not None:
        arrays["centers"] = clf.centers
        arrays["radius"] = clf.radius
    for i, label in enumerate(clf.labels):
        m = clf.models[label]
        arrays[f"m{i}_startprob"] = m.startprob
        arrays[f"m{i}_transmat"] = m.transmat
        if m.emission is not None:
            arrays[f"m{i}_emission"] = m.emission
        else:
            assert m.means is not None and m.covars is not None
            arrays[f"m{i}_means"] = m.means
            arrays[f"m{i}_covars"] = m.covars
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    write_atomic(d / "arrays.npz", buf.getvalue())
    meta = {
        "format": FORMAT,
        "config": clf.config(),
        "selection": None if clf.selection is None else clf.selection.to_json(),
        "labels": clf.labels,
        "n_channels": clf.n_channels,
        "factor": clf.factor,
        "thresholds": clf.thresholds,
        "temperature": clf.temperature,
        "rest_posture": None if clf.rest_posture is None else [float(x) for x in clf.rest_posture],
        "members": [f"member{j}" for j in range(2, len(clf.ensemble) + 2)],
    }
    for j, member in enumerate(clf.ensemble, start=2):
        save_model(member, d / f"member{j}")
    write_atomic(d / "model.json", json.dumps(meta, indent=2) + "\n")
    return d


def _read_meta(d: Path) -> dict[str, Any]:
    try:
        meta = json.loads((d / "model.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ModelFileError(f"{d}: no model.json (not a saved HMMClassifier)") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ModelFileError(f"{d / 'model.json'}: not valid JSON ({err})") from None
    except OSError as err:
        raise ModelFileError(f"{d / 'model.json'}: cannot be read ({err.strerror})") from None
    if not isinstance(meta, dict) or meta.get("format") not in READS:
        got = meta.get("format") if isinstance(meta, dict) else None
        raise ModelFileError(f"{d / 'model.json'}: format {got!r}, expected one of {', '.join(READS)}")
    return meta


def _read_arrays(d: Path) -> dict[str, np.ndarray]:
    try:
        with np.load(d / "arrays.npz", allow_pickle=False) as npz:
            return {k: np.asarray(npz[k]) for k in npz.files}
    except FileNotFoundError:
        raise ModelFileError(f"{d}: no arrays.npz") from None
    except (OSError, ValueError, EOFError) as err:
        raise ModelFileError(f"{d / 'arrays.npz'}: not a readable npz without objects ({err})") from None


class _Arrays:
    """Typed, checked access to the arrays of one model file."""

    def __init__(self, path: Path, arrays: dict[str, np.ndarray]) -> None:
        self.path, self.arrays = path, arrays

    def get(self, key: str, shape: tuple[int | None, ...]) -> np.ndarray:
        if key not in self.arrays:
            raise ModelFileError(f"{self.path}: missing array '{key}'")
        a = self.arrays[key]
        if a.dtype.kind not in "fiu" or a.ndim != len(shape) or any(
            s is not None and s != n for s, n in zip(shape, a.shape, strict=True)
        ):
            raise ModelFileError(f"{self.path}: '{key}' has shape {a.shape}, expected {shape}")
        a = a.astype(float)
        if not np.all(np.isfinite(a)):
            raise ModelFileError(f"{self.path}: '{key}' contains NaN or infinite values")
        return a

    def stochastic(self, key: str, shape: tuple[int | None, ...]) -> np.ndarray:
        a = self.get(key, shape)
        if np.any(a < 0) or not np.allclose(a.sum(axis=-1), 1.0, atol=1e-6):
            raise ModelFileError(f"{self.path}: '{key}' is not a probability table")
        return a

    def covars(self, i: int, s: int, dim: int, kind: str) -> np.ndarray:
        if f"m{i}_variances" in self.arrays and f"m{i}_covars" not in self.arrays:  # format /1
            self.arrays[f"m{i}_covars"] = self.arrays[f"m{i}_variances"]
        c = self.get(f"m{i}_covars", (s, dim) if kind == "diag" else (s, dim, dim))
        ok = np.all(c > 0) if kind == "diag" else np.all(np.linalg.eigvalsh(0.5 * (c + c.transpose(0, 2, 1))) > 0)
        if not ok:
            raise ModelFileError(f"{self.path}: 'm{i}_covars' must be positive (definite)")
        return c


def load_model(d: Path) -> HMMClassifier:
    """Read a folder written by `save_model` (or by format /1), checking every array."""
    from learning.actions.select import Selection

    meta = _read_meta(d)
    where = d / "model.json"
    try:
        cfg = dict(meta["config"])
        if meta["format"] != FORMAT:
            cfg = {**_V1_SETTINGS, **cfg}
        clf = HMMClassifier(**cfg)
        if clf.auto:
            raise ValueError("the configuration leaves settings unchosen")
        labels = [str(x) for x in meta["labels"]]
        n_channels = int(meta["n_channels"])
        factor = int(meta.get("factor", 1))
        thresholds = {str(k): float(v) for k, v in meta["thresholds"].items()}
        temperature = float(meta["temperature"])
        selection = Selection.from_json(meta["selection"]) if meta.get("selection") else None
        rest = meta.get("rest_posture")
        rest_posture = None if rest is None else np.asarray([float(x) for x in rest])
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        raise ModelFileError(f"{where}: malformed ({err})") from None
    except ModelFileError:
        raise
    except Exception as err:  # an InputError of the constructor: a setting out of range
        raise ModelFileError(f"{where}: malformed ({err})") from None
    if not labels or thresholds and set(thresholds) != set(labels):
        raise ModelFileError(f"{where}: labels and thresholds disagree")
    if not np.isfinite(temperature) or temperature <= 0:
        raise ModelFileError(f"{where}: temperature must be positive, got {temperature}")
    if rest_posture is not None and (rest_posture.shape != (n_channels,) or not np.all(np.isfinite(rest_posture))):
        raise ModelFileError(f"{where}: rest_posture must be {n_channels} finite values")
    if factor < 1 or n_channels < 1:
        raise ModelFileError(f"{where}: factor and n_channels must be >= 1")
    arr = _Arrays(d / "arrays.npz", _read_arrays(d))
    assert clf.features is not None
    dim = n_channels * (2 if clf.features == "both" else 1)
    clf.labels, clf.n_channels, clf.thresholds, clf.factor = labels, n_channels, thresholds, factor
    clf.temperature, clf.selection, clf.rest_posture = temperature, selection, rest_posture
    clf.mean = arr.get("mean", (dim,))
    clf.scale = arr.get("scale", (dim,))
    if np.any(clf.scale <= 0):
        raise ModelFileError(f"{d / 'arrays.npz'}: 'scale' must be positive")
    if clf.emission == "discrete":
        clf.centers = arr.get("centers", (clf.n_symbols, dim))
        clf.radius = arr.get("radius", (clf.n_symbols,))
    for i, label in enumerate(labels):
        start = arr.stochastic(f"m{i}_startprob", (None,))
        s = start.shape[0]
        trans = arr.stochastic(f"m{i}_transmat", (s, s))
        if clf.emission == "discrete":
            emis = arr.stochastic(f"m{i}_emission", (s, clf.n_symbols))
            if np.any(emis <= 0):
                raise ModelFileError(f"{d / 'arrays.npz'}: 'm{i}_emission' has zero probabilities")
            clf.models[label] = StateModel(start, trans, emission=emis)
        else:
            assert clf.covariance is not None
            covars = arr.covars(i, s, dim, clf.covariance)
            clf.models[label] = StateModel(start, trans, means=arr.get(f"m{i}_means", (s, dim)), covars=covars)
    clf.ensemble = _members(d, meta, clf)
    return clf


def _members(d: Path, meta: dict[str, Any], clf: HMMClassifier) -> list[HMMClassifier]:
    """The further members of a model average: sub-folders named in `members`, alike in labels
    and channels."""
    names = meta.get("members") or []
    if not isinstance(names, list) or not all(isinstance(n, str) and n.startswith("member") and n[6:].isdigit()
                                              for n in names):
        raise ModelFileError(f"{d / 'model.json'}: 'members' must list member<N> sub-folders")
    out = []
    for name in names:
        m = load_model(d / name)
        if m.labels != clf.labels or m.n_channels != clf.n_channels or m.ensemble:
            raise ModelFileError(f"{d / name}: a member's labels or channels differ from the model's")
        out.append(m)
    return out
