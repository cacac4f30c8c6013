"""`pad train-actions` and `pad classify`: data formats, the saved model, reports, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from learning.actions import HMMClassifier
from pad.cli import app
from perception.skeleton import SkeletonStream, write_skeleton

runner = CliRunner()
#: Every setting but the number of states: a small, fast choice.
MOST = ["--emission", "gaussian", "--covariance", "diag", "--topology", "ergodic", "--features", "raw",
        "--standardise", "global", "--resample", "0"]


def _data(root: Path) -> Path:
    rng = np.random.default_rng(0)
    for label, f in (("waving", 2.0), ("resting", 0.2)):
        for i in range(3):
            t = np.arange(40) / 20.0
            x = np.stack([np.sin(2 * np.pi * f * t + rng.uniform(0, 6)), np.cos(2 * np.pi * f * t)], 1)
            s = SkeletonStream(t, x + rng.normal(0, 0.05, x.shape), ("a", "b"))
            write_skeleton(root / label / f"rec{i}{'.csv' if i == 0 else '.npz'}", s)
    return root


def _ts(path: Path, n: int, seed: int, labels: tuple[str, ...] = ("up", "down")) -> Path:
    rng = np.random.default_rng(seed)
    lines = ["@problemName toy", "@univariate true", "@classLabel true up down", "@data"]
    for _ in range(n):
        for lb in labels:
            x = np.linspace(0, 1, int(rng.integers(20, 30))) * (1 if lb == "up" else -1) + rng.normal(0, 0.1)
            lines.append(",".join(f"{v:.4f}" for v in x) + f":{lb}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_trains_and_writes_a_loadable_model(tmp_path: Path) -> None:
    data = _data(tmp_path / "data")
    res = runner.invoke(app, ["train-actions", str(data), "--out", str(tmp_path / "m"), "--states", "3",
                              "--paths", "1", *MOST, "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["labels"] == ["resting", "waving"] and out["channels"] == ["a", "b"]
    assert out["cv_accuracy"] is None and out["config"]["n_states"] == 3  # everything given
    clf = HMMClassifier.load(tmp_path / "m")
    assert clf.labels == ["resting", "waving"]


def test_a_ts_file_trains_with_the_choice_printed_and_classify_reports(tmp_path: Path) -> None:
    train, test = _ts(tmp_path / "t_TRAIN.ts", 4, 0), _ts(tmp_path / "t_TEST.ts", 3, 1)
    res = runner.invoke(app, ["train-actions", str(train), "-o", str(tmp_path / "m"), *MOST,
                              "--test", str(test), "--workers", "1"])
    assert res.exit_code == 0, res.output
    assert "chosen by 4-fold cross-validation" in res.stdout and "CV accuracy" in res.stdout
    assert "size: " in res.output and "x 4 folds" in res.output  # each stage of the search shows
    assert (tmp_path / "m" / "test" / "confusion.png").stat().st_size > 1000
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    assert meta["format"] == "pad.hmm-classifier/2" and meta["selection"]["cv_accuracy"] > 0.9
    res = runner.invoke(app, ["classify", str(tmp_path / "m"), str(test), "-o", str(tmp_path / "rep"), "--json"])
    assert res.exit_code == 0, res.output
    rep = json.loads(res.stdout.strip().splitlines()[-1])
    assert rep["accuracy"] == 1.0 and rep["n"] == 6 and rep["recall"] == {"down": 1.0, "up": 1.0}
    assert rep["confusion"] == [[3, 0], [0, 3]]
    md = (tmp_path / "rep" / "confusion.md").read_text()
    assert "| **up** | – | 3 | 1.000 |" in md and (tmp_path / "rep" / "confusion.png").is_file()


def test_bad_ts_files_exit_2_with_one_line(tmp_path: Path) -> None:
    good = _ts(tmp_path / "good.ts", 3, 0)
    text = good.read_text()
    cases = {
        "truncated.ts": text[: len(text) // 2 + 7],
        "unknown.ts": text.replace(":down\n", ":sideways\n", 1),
        "mixed.ts": text.replace(":up\n", ":1,2,3:up\n", 1),
    }
    for name, body in cases.items():
        (tmp_path / name).write_text(body)
        res = runner.invoke(app, ["train-actions", str(tmp_path / name), "-o", str(tmp_path / "m")])
        lines = [ln for ln in res.output.splitlines() if ln.strip()]
        assert res.exit_code == 2, (name, res.output)
        assert len(lines) == 1 and f"{tmp_path / name}:" in lines[0] and "Traceback" not in res.output, name
    res = runner.invoke(app, ["classify", str(tmp_path / "nomodel"), str(good)])
    assert res.exit_code == 2 and "no model.json" in res.output


def test_bad_data_exits_2_with_one_line(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    res = runner.invoke(app, ["train-actions", str(tmp_path / "empty"), "--out", str(tmp_path / "m")])
    assert res.exit_code == 2 and "no recordings" in res.output
    data = _data(tmp_path / "data")
    (data / "waving" / "bad.csv").write_text("t,a,b\n0,1,nan\n0.1,1,2\n")
    res = runner.invoke(app, ["train-actions", str(data), "--out", str(tmp_path / "m")])
    assert res.exit_code == 2 and "NaN" in res.output and "Traceback" not in res.output
    res = runner.invoke(app, ["train-actions", str(data), "--out", str(tmp_path / "m"), "--emission", "poisson"])
    assert res.exit_code == 2
    res = runner.invoke(app, ["train-actions", str(data), "--out", str(tmp_path / "m"), "--paper", "--states", "4"])
    assert res.exit_code == 2 and "--paper fixes every setting" in res.output
    res = runner.invoke(app, ["train-actions", str(data), "--out", str(tmp_path / "m"), "--paper", "--members", "3"])
    assert res.exit_code == 2 and "--paper fixes every setting" in res.output
    fixed = ["--states", "3", "--emission", "gaussian", "--topology", "left-right", "--features", "raw",
             "--standardise", "global", "--resample", "0", "--paths", "1", "--covariance", "diag"]
    res = runner.invoke(app, ["train-actions", str(data), "--out", str(tmp_path / "m"), *fixed, "--members", "3"])
    assert res.exit_code == 2 and "members=3 averages" in res.output and not (tmp_path / "m").exists()
