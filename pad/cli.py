"""The ``pad`` command line. Commands live in ``pad.commands.*``, one module per area."""

from __future__ import annotations

import typer

from pad import __version__
from pad.commands import (
    _common,
    actions,
    bags,
    demo,
    execution,
    learning,
    perception,
    pipeline,
    planning,
    reach,
    scanning,
)

app = typer.Typer(
    name="pad",
    help="PAD: learn robot assembly from human demonstration (PDDL 3.0, perception, learning, Baxter).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"pad {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
    verbose: int = typer.Option(0, "-v", "--verbose", count=True, help="More output on stderr."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="Only errors on stderr."),
) -> None:
    """PAD command line."""
    _common.verbosity.level = -1 if quiet else verbose


for _module in (planning, scanning, perception, actions, learning, reach, execution, pipeline, demo, bags):
    _module.register(app)


def main() -> None:
    """Console-script entry point."""
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
