"""`pad` commands for actions: `pad train-actions DATA --out MODEL`, `pad classify MODEL DATA`."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from domains.errors import InputError
from pad.commands._common import JsonOpt, SeedOpt, emit_json, guard, info

DATA_HELP = ("A UEA/UCR .ts file (class labels; uni- or multivariate, any lengths) or a folder "
             "DATA/<label>/*.npz|*.csv of skeleton recordings (the folder name is the label).")


def _check_out(out: Path, data: Path) -> None:
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
    if out.resolve() == data.resolve() or data.is_dir() and data.resolve() in out.resolve().parents:
        raise InputError(f"{out}: must not be inside DATA (user input is never overwritten)")


def _describe(cfg: dict[str, Any]) -> str:
    em = (f"discrete ({cfg['n_symbols']} symbols)" if cfg["emission"] == "discrete"
          else f"gaussian ({cfg['covariance']})")
    rs = f", resampled to <= {cfg['resample']} frames" if cfg["resample"] else ""
    top = f"left-right x {cfg['paths']} paths" if cfg["topology"] == "left-right" and cfg["paths"] > 1 else cfg["topology"]
    return (f"{top}, {cfg['n_states']} states, {em}, {cfg['features']} features, "
            f"{cfg['standardise']} standardisation{rs}")


def _report_test(clf: Any, test: Any, out_dir: Path | None) -> dict[str, Any]:
    """Evaluate on `test` (LabelledSequences); write confusion.md/.png into `out_dir` when given."""
    from learning.actions.evaluation import evaluate, plot_confusion

    ev = evaluate(clf, test)
    result = ev.to_json()
    if out_dir is not None:
        from domains.files import write_atomic

        result["markdown"] = str(write_atomic(out_dir / "confusion.md", ev.markdown()))
        result["png"] = str(plot_confusion(ev, out_dir / "confusion.png", title=f"{Path(test.source).name}: accuracy {ev.accuracy:.3f}"))
    result["table"] = ev.markdown()
    return result


def _print_test(result: dict[str, Any]) -> None:
    typer.echo(result["table"], nl=False)
    worst = sorted((v, k) for k, v in result["recall"].items() if v is not None)[:3]
    typer.echo("lowest recall: " + ", ".join(f"{k} {v:.3f}" for v, k in worst))
    if "png" in result:
        typer.echo(f"wrote {result['markdown']} and {result['png']}")


def train_actions(
    data: Path = typer.Argument(..., help=DATA_HELP),
    out: Path = typer.Option(..., "-o", "--out", help="Model folder to write (model.json + arrays.npz)."),
    paper: bool = typer.Option(False, "--paper", help="The paper's setting: 10 states, 8 symbols, discrete, ergodic, raw."),
    states: int | None = typer.Option(None, "--states", min=1, help="Hidden states per HMM (default: chosen)."),
    symbols: int | None = typer.Option(None, "--symbols", min=2, help="K-means symbols of discrete emissions (default: chosen)."),
    emission: str | None = typer.Option(None, "--emission", help="discrete | gaussian (default: chosen)."),
    covariance: str | None = typer.Option(None, "--covariance", help="diag | full | tied, gaussian emissions (default: chosen)."),
    topology: str | None = typer.Option(None, "--topology", help="ergodic | left-right (default: chosen)."),
    features: str | None = typer.Option(None, "--features", help="raw | velocity | both (default: chosen)."),
    standardise: str | None = typer.Option(None, "--standardise", help="global | sequence (default: chosen)."),
    paths: int | None = typer.Option(None, "--paths", min=1, help="Parallel left-right chains per label (default: chosen)."),
    resample: int | None = typer.Option(None, "--resample", min=0, help="Block-average long sequences to about this many frames; 0 = never (default: chosen)."),
    members: int | None = typer.Option(None, "--members", min=1, help="Average the N best settings found (default: chosen; 1 for spotting)."),
    test: Path | None = typer.Option(None, "--test", help="Labelled test data (same formats as DATA): accuracy, confusion matrix, recall."),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Processes for choosing the settings (default: up to 2)."),
    select: bool = typer.Option(False, "--select", hidden=True, help="Kept for old scripts: choosing is the default."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Train one HMM per label (paper 3.3.1); settings not given are chosen by cross-validation.

    Every setting left out (states, emission, covariance, symbols, topology, paths, features,
    standardisation, resampling) is chosen by stratified cross-validation (5 folds, 3 from 150 recordings on) on DATA only;
    the choice and its CV accuracy are printed and saved with the model. The best few settings
    may be averaged (--members; chosen by CV too): a model for `pad learn` needs --members 1,
    --standardise global and --resample 0.
    """
    from learning.actions.data import read_labelled
    from learning.actions.hmm import HMMClassifier
    from learning.actions.select import n_folds
    from learning.trainer import rest_posture_of
    from learning.trainer import train_actions as train_actions_on

    _check_out(out, data)
    if test is not None and not test.exists():
        raise InputError(f"{test}: no such file or folder (--test)")
    given: dict[str, Any] = {"n_states": states, "n_symbols": symbols, "emission": emission, "covariance": covariance,
             "topology": topology, "features": features, "standardise": standardise, "resample": resample,
                             "paths": paths}
    if paper and any(v is not None for v in [*given.values(), members]):
        raise InputError("--paper fixes every setting; give it alone or give the settings")
    clf = HMMClassifier.paper(seed=seed) if paper else HMMClassifier(**given, members=members, seed=seed,
                                                                              workers=workers)
    train = read_labelled(data)
    if len(train.label_set) < 2:
        raise InputError(f"{data}: need recordings of at least two labels, found {train.label_set}")
    test_data = read_labelled(test) if test is not None else None  # bad test input fails before training
    info(f"{len(train.sequences)} recordings of {len(train.label_set)} labels, {len(train.channels)} channels")
    if clf.auto:
        info(f"choosing {', '.join(k for k, v in clf.config().items() if v is None)} by cross-validation ...")
    folds = n_folds(list(train.labels))

    def stage(name: str, n: int) -> None:
        if n:
            info(f"  {name}: {n} settings x {folds} folds")

    train_actions_on(train, clf, progress=stage)
    clf.rest_posture = rest_posture_of(train.sequences)  # recordings with idle periods show the trainer's
    clf.save(out)
    train_acc = sum(p == y for p, y in zip(clf.predict(list(train.sequences)), train.labels, strict=True)) / len(train.labels)
    sel = clf.selection
    result: dict[str, Any] = {
        "model": str(out), "labels": clf.labels, "channels": list(train.channels), "config": clf.config(),
        "n_recordings": len(train.sequences), "training_accuracy": round(train_acc, 4),
        "cv_accuracy": None if sel is None else round(sel.cv_accuracy, 4),
        "cv_folds": None if sel is None else sel.n_folds, "fixed": sorted(clf.fixed),
        "selection_seconds": None if sel is None else round(sel.seconds, 1),
        "members": 1 + len(clf.ensemble), "members_cv": None if sel is None else round(sel.members_cv, 4),
        "temperature": clf.temperature,
    }
    if test_data is not None:
        result["test"] = _report_test(clf, test_data, out / "test")
    if json_out:
        emit_json(result)
        return
    _print_trained(clf, out, result)


def _print_trained(clf: Any, out: Path, result: dict[str, Any]) -> None:
    """The human-readable summary of `pad train-actions`."""
    sel = clf.selection
    typer.echo(f"trained {len(clf.labels)} HMMs: {_describe(clf.config())} -> {out}")
    if sel is not None:
        typer.echo(f"chosen by {sel.n_folds}-fold cross-validation on DATA ({len(sel.trials)} settings tried, "
                   f"{sel.seconds:.0f} s): CV accuracy {sel.cv_accuracy:.3f}")
    if clf.ensemble:
        typer.echo(f"averaging the {1 + len(clf.ensemble)} best settings: CV accuracy {sel.members_cv:.3f}")
    typer.echo(f"training accuracy {result['training_accuracy']:.3f}")
    if "test" in result:
        _print_test(result["test"])


def classify(
    model: Path = typer.Argument(..., help="Model folder written by `pad train-actions`."),
    data: Path = typer.Argument(..., help="Labelled test data: " + DATA_HELP),
    out: Path | None = typer.Option(None, "-o", "--out", help="Folder for confusion.md and confusion.png."),
    json_out: bool = JsonOpt,
) -> None:
    """Classify labelled recordings: accuracy, confusion matrix (markdown, PNG) and recall per label."""
    from learning.actions.data import read_labelled
    from learning.actions.hmm import HMMClassifier

    if out is not None:
        _check_out(out, data)
    clf = HMMClassifier.load(model)
    result = _report_test(clf, read_labelled(data), out)
    if json_out:
        emit_json({"model": str(model), **result})
        return
    _print_test(result)


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("train-actions")(guard(train_actions))
    app.command("classify")(guard(classify))
