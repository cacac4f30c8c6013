"""`pad train-actions`: the DATA/<label>/*.npz|csv format, output model, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from learning.actions import HMMClassifier
from pad.cli import app
from perception.skeleton import SkeletonStream, write_skeleton

runner = CliRunner()


def _data(root: Path) -> Path:
    rng = np.random.default_rng(0)
    for label, f in (("waving", 2.0), ("resting", 0.2)):
        for i in range(3):
            t = np.arange(40) / 20.0
            x = np.stack([np.sin(2 * np.pi * f * t + rng.uniform(0, 6)), np.cos(2 * np.pi * f * t)], 1)
            s = SkeletonStream(t, x + rng.normal(0, 0.05, x.shape), ("a", "b"))
            write_skeleton(root / label / f"rec{i}{'.csv' if i == 0 else '.npz'}", s)
    return root


def test_trains_and_writes_a_loadable_model(tmp_path: Path) -> None:
    data = _data(tmp_path / "data")
    res = runner.invoke(app, ["train-actions", str(data), "--out", str(tmp_path / "m"), "--states", "3",
                              "--emission", "gaussian", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["labels"] == ["resting", "waving"] and out["channels"] == ["a", "b"]
    clf = HMMClassifier.load(tmp_path / "m")
    assert clf.labels == ["resting", "waving"]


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
