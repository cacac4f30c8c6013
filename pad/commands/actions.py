"""`pad` commands for actions: `pad train-actions DATA --out MODEL`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from domains.errors import InputError
from pad.commands._common import JsonOpt, SeedOpt, emit_json, guard, info

SUFFIXES = (".npz", ".csv")


def read_training_folder(data: Path) -> tuple[list[Any], list[str], list[str]]:
    """DATA/<label>/*.npz|*.csv skeleton streams -> (angle arrays, labels, channel names)."""
    from perception.skeleton import read_skeleton

    if not data.is_dir():
        raise InputError(f"{data}: not a folder (expected DATA/<label>/*.npz|*.csv)")
    seqs, labels = [], []
    names: tuple[str, ...] | None = None
    for sub in sorted(p for p in data.iterdir() if p.is_dir() and not p.name.startswith(".")):
        for f in sorted(p for p in sub.iterdir() if p.suffix.lower() in SUFFIXES):
            stream = read_skeleton(f)
            if names is None:
                names = stream.names
            elif stream.names != names:
                raise InputError(f"{f}: channels {list(stream.names)} differ from {list(names)}")
            seqs.append(stream.angles)
            labels.append(sub.name)
    if not seqs:
        raise InputError(f"{data}: no recordings found (expected DATA/<label>/*.npz|*.csv)")
    if len(set(labels)) < 2:
        raise InputError(f"{data}: need recordings of at least two labels, found {sorted(set(labels))}")
    return seqs, labels, list(names or ())


def train_actions(
    data: Path = typer.Argument(..., help="Folder DATA/<label>/*.npz|*.csv of skeleton recordings."),
    out: Path = typer.Option(..., "-o", "--out", help="Model folder to write (model.json + arrays.npz)."),
    paper: bool = typer.Option(False, "--paper", help="The paper's setting: 10 states, 8 symbols, discrete, ergodic, raw."),
    select: bool = typer.Option(False, "--select", help="Choose the setting by 3-fold cross-validation."),
    states: int | None = typer.Option(None, "--states", help="Hidden states per HMM."),
    symbols: int = typer.Option(8, "--symbols", help="K-means symbols (discrete emission)."),
    emission: str | None = typer.Option(None, "--emission", help="discrete | gaussian"),
    topology: str | None = typer.Option(None, "--topology", help="ergodic | left-right"),
    features: str | None = typer.Option(None, "--features", help="raw | velocity"),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Train one HMM per action label from labelled skeleton recordings (paper 3.3.1)."""
    from learning.actions.cv import cross_validate
    from learning.actions.hmm import HMMClassifier

    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
    if out.resolve() == data.resolve():
        raise InputError("--out must not be the DATA folder (user input is never overwritten)")
    seqs, labels, names = read_training_folder(data)
    info(f"{len(seqs)} recordings of {len(set(labels))} labels, {len(names)} channels")
    cv: list[dict[str, Any]] = []
    if paper:
        clf = HMMClassifier.paper(seed=seed)
    else:
        defaults = HMMClassifier()
        cfg: dict[str, Any] = {
            "n_states": states if states is not None else defaults.n_states,
            "n_symbols": symbols,
            "emission": emission or defaults.emission,
            "topology": topology or defaults.topology,
            "features": features or defaults.features,
        }
        if select:
            info("choosing the setting by 3-fold cross-validation ...")
            results = cross_validate(seqs, labels, seed=seed)
            cv = [{"config": r.config, "accuracy": r.accuracy, "folds": list(r.folds)} for r in results]
            cfg = {**results[0].config}
        clf = HMMClassifier(**cfg, seed=seed)
    clf.fit(seqs, labels)
    clf.save(out)
    train_acc = sum(p == y for p, y in zip(clf.predict(seqs), labels, strict=True)) / len(labels)
    result = {
        "model": str(out),
        "labels": clf.labels,
        "channels": names,
        "config": clf.config(),
        "n_recordings": len(seqs),
        "training_accuracy": round(train_acc, 4),
        "temperature": clf.temperature,
        "cross_validation": cv,
    }
    if json_out:
        emit_json(result)
    else:
        typer.echo(f"trained {len(clf.labels)} HMMs ({clf.emission}, {clf.topology}, {clf.features}, "
                   f"{clf.n_states} states) -> {out}; training accuracy {train_acc:.3f}")


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("train-actions")(guard(train_actions))
