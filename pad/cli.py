"""The ``pad`` command line. Commands live in ``pad.commands.*``, one module per area.

The command modules import only typer and rich at the top (heavy packages inside the commands
that need them), so ``pad --help`` and ``pad check`` start fast.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

if "plan" in sys.argv:  # `pad plan`: Fast Downward may start on its files while the CLI loads
    from planner import early

    early.start(sys.argv)

import typer
from typer.core import TyperGroup

from pad import __version__
from pad.commands import (
    _common,
    actions,
    bags,
    demo,
    editing,
    execution,
    learning,
    perception,
    pipeline,
    planning,
    reach,
    scanning,
)
from pad.commands._common import click_exceptions


class PadGroup(TyperGroup):
    """The root group: usage errors print the one error line too (and JSON with --json)."""

    def main(self, args: Sequence[str] | None = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True, windows_expand_args: bool = True,
             **extra: Any) -> Any:
        argv = list(sys.argv[1:] if args is None else args)
        if not standalone_mode:
            return super().main(argv, prog_name, complete_var, False, windows_expand_args, **extra)
        try:
            rv = super().main(argv, prog_name or "pad", complete_var, False, windows_expand_args, **extra)
        except click_exceptions.NoArgsIsHelpError as e:
            typer.echo(e.ctx.get_help() if e.ctx is not None else "")
            sys.exit(0)
        except click_exceptions.ClickException as e:
            sys.exit(_usage_error(e, as_json="--json" in argv))
        except typer.Abort:
            sys.exit(_usage_error(click_exceptions.ClickException("aborted"), as_json="--json" in argv, code=1))
        sys.exit(rv if isinstance(rv, int) else 0)


def _usage_error(e: click_exceptions.ClickException, *, as_json: bool, code: int | None = None) -> int:
    """Render a click usage error as ``pad: error: ... (see 'pad CMD --help')``."""
    code = e.exit_code if code is None else code
    ctx = getattr(e, "ctx", None)
    hint = f" (see '{ctx.command_path} --help')" if isinstance(e, click_exceptions.UsageError) and ctx is not None else ""
    message = e.format_message() + hint
    _common.stderr.print(f"pad: error: {message}", markup=False)
    if as_json:
        _common.emit_json({"error": message, "file": None, "line": None, "col": None, "exit_code": code})
    return code


app = typer.Typer(
    name="pad",
    cls=PadGroup,
    help="PAD: learn robot assembly from human demonstration (PDDL 3.0, perception, learning, Baxter).",
    no_args_is_help=True,
    add_completion=False,
    rich_markup_mode=None,  # plain help: rich's help renderer costs more start-up than all of pad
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
    as_json: bool = typer.Option(False, "--json", help="Every command: one JSON object on stdout (errors too)."),
    seed: int | None = typer.Option(None, "--seed", help="Every command: the seed of every random process."),
) -> None:
    """PAD command line. -v/-q/--json/--seed work here or after the command."""
    _common.verbosity.level = -1 if quiet else verbose
    _common.root.json = as_json
    _common.root.seed = seed


for _module in (planning, editing, scanning, perception, actions, learning, reach, execution, pipeline, demo, bags):
    _module.register(app)


def _invoked(argv: list[str]) -> str | None:
    """The command word of ``argv`` (after the root options), or None."""
    i = 0
    while i < len(argv) and argv[i].startswith("-"):
        i += 2 if argv[i] == "--seed" else 1
    return argv[i] if i < len(argv) else None


def main() -> None:
    """Console-script entry point."""
    # typer builds every registered command's click parameters before dispatching (0.01-0.02 s
    # CPU for twenty commands, on every start-up): a known command word needs only its own
    every = app.registered_commands
    word = _invoked(sys.argv[1:])
    app.registered_commands = [c for c in every if c.name == word] or every
    try:
        app()
    finally:
        app.registered_commands = every


if __name__ == "__main__":  # pragma: no cover
    main()
