"""What every command shares: error → one line + exit code, JSON output, verbosity, options."""

from __future__ import annotations

import functools
import json
import os
import sys
from collections.abc import Callable
from typing import Any, NoReturn, TypeVar

import typer
from rich.console import Console

from domains.errors import PadError

#: Exit codes of every command (DESIGN.md §3).
EXIT_OK = 0
EXIT_NEGATIVE = 1  # no plan, invalid plan, failed execution, no confident alignment
EXIT_BAD_INPUT = 2
EXIT_ENGINE = 3

stdout = Console(soft_wrap=True, highlight=False)
stderr = Console(stderr=True, soft_wrap=True, highlight=False)


class _Verbosity:
    level = 0  # -1 quiet, 0 normal, 1+ verbose


verbosity = _Verbosity()

F = TypeVar("F", bound=Callable[..., Any])


def die(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print one error line on stderr and exit with ``code``."""
    line = message if ": error: " in message or message.startswith("error:") else f"error: {message}"
    stderr.print(line, markup=False)
    raise typer.Exit(code)


def guard(fn: F) -> F:
    """Map PadError (and stray exceptions) to one line on stderr and the documented exit code."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except (typer.Exit, typer.Abort, SystemExit):
            raise
        except PadError as err:
            for line in str(err).splitlines() or ["error"]:
                msg = line if ": error: " in line else f"error: {line}"
                stderr.print(msg, markup=False)
            raise typer.Exit(err.exit_code) from None
        except KeyboardInterrupt:
            stderr.print("error: interrupted", markup=False)
            raise typer.Exit(130) from None
        except MemoryError:
            die("out of memory", EXIT_ENGINE)
        except Exception as err:  # a bug of ours: still one line, no traceback unless asked
            if os.environ.get("PAD_DEBUG"):
                raise
            die(f"internal error: {type(err).__name__}: {err} (set PAD_DEBUG=1 for a traceback)", EXIT_ENGINE)

    return wrapper  # type: ignore[return-value]


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    sys.stdout.write(json.dumps(obj, indent=None, sort_keys=False, default=json_default) + "\n")
    sys.stdout.flush()


def json_default(o: Any) -> Any:
    """JSON encoder fallback: numpy scalars and arrays, paths."""
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    if hasattr(o, "__fspath__"):
        return os.fspath(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def info(message: str) -> None:
    """A progress/info line on stderr unless -q."""
    if verbosity.level >= 0:
        stderr.print(message, markup=False)


def debug(message: str) -> None:
    """A line on stderr only with -v."""
    if verbosity.level > 0:
        stderr.print(message, markup=False)


# Shared option declarations (CONTRACTS.md §10): every command takes these.
JsonOpt = typer.Option(False, "--json", help="Print one JSON object on stdout.")
SeedOpt = typer.Option(0, "--seed", help="Seed of every random process.")
