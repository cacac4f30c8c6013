"""What every command shares: one way to fail, JSON output, verbosity, shared options, checks.

Every command is wrapped by :func:`guard`, which

- gives it ``-v/-q`` (and ``--json``/``--seed`` if it lacks them), so the four work before or
  after the subcommand name (``pad -q plan ...`` and ``pad plan ... -q`` alike);
- rejects a ``nan``/``inf`` value of any float option and an output path (``-o/--out``, or an
  option whose help says "Write ...") in a place nothing can be written, before the command
  does any work, and afterwards says where it wrote each output the command did not name;
- turns every error into one line on stderr, ``pad: error: ...`` (``file:line:col: error: ...``
  for an error located in a file), and with ``--json`` also into one JSON object on stdout,
  ``{"error", "file", "line", "col", "exit_code"}``, then exits with the error's code.

Commands check what only they know (a file that must be a ``.ply``, a folder that must be
empty) with :func:`check_output_file`, :func:`check_output_dir` and :func:`check_number` at
their start. Exit codes: see :data:`EXIT_CODES` (docs/formats.md lists them for users).
"""

from __future__ import annotations

import functools
import inspect
import json
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, NoReturn, TypeVar, cast

import typer

try:  # typer vendors its click from 0.2x on; both expose the same names
    from typer._click import exceptions as click_exceptions  # noqa: F401 (pad.cli uses it)
    from typer._click.core import ParameterSource
    from typer._click.globals import get_current_context
except ImportError:  # pragma: no cover - an older typer on the click package
    from click import exceptions as click_exceptions  # type: ignore[no-redef]  # noqa: F401
    from click import get_current_context  # type: ignore[no-redef]
    from click.core import ParameterSource  # type: ignore[no-redef, assignment]

from domains.errors import InputError, PadError

if TYPE_CHECKING:
    from rich.console import Console

EXIT_OK = 0
EXIT_NEGATIVE = 1  # a negative answer: no plan, invalid plan, failed execution, no confident alignment
EXIT_BAD_INPUT = 2  # bad input or usage: malformed files, wrong options, unwritable outputs
EXIT_ENGINE = 3  # an engine failure or a time-out (and PAD's own bugs: "internal error")
EXIT_INTERRUPTED = 130

#: What each exit code means, the one table every command follows.
EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success",
    EXIT_NEGATIVE: "a negative answer: no plan exists, the plan breaks a precondition, a constraint or the goal, "
                   "the execution failed, no confident alignment, nothing recognised",
    EXIT_BAD_INPUT: "bad input or usage: a malformed file, an unknown name, a wrong option value, "
                    "an output path that cannot be written",
    EXIT_ENGINE: "an engine failure or a time-out",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C)",
}

class _LazyConsole:
    """A rich Console made on first use: importing rich costs start-up `pad --help` does not need."""

    def __init__(self, **options: Any) -> None:
        self._options = options
        self._console: Console | None = None

    def _get(self) -> Console:
        if self._console is None:
            from rich.console import Console

            self._console = Console(**self._options)
        return self._console

    def __getattr__(self, name: str) -> Any:
        return getattr(self._get(), name)

    def __enter__(self) -> Console:  # `with console:` looks these up on the type
        return self._get().__enter__()

    def __exit__(self, *exc: Any) -> None:
        self._get().__exit__(*exc)


stdout = cast("Console", _LazyConsole(soft_wrap=True, highlight=False))
stderr = cast("Console", _LazyConsole(stderr=True, soft_wrap=True, highlight=False))


class _Verbosity:
    level = 0  # -1 quiet, 0 normal, 1+ verbose


class _RootOptions:
    """Options given before the subcommand (``pad --json plan ...``); the command's own win."""

    json = False
    seed: int | None = None


verbosity = _Verbosity()
root = _RootOptions()
_json_errors = [False]  # whether the running command prints its errors as JSON too
_announced: list[str] = []  # the running command's own "wrote ..." lines

F = TypeVar("F", bound=Callable[..., Any])

# Shared option declarations: every command takes these (guard adds them where missing).
JsonOpt = typer.Option(False, "--json", help="Print one JSON object on stdout (errors too).")
SeedOpt = typer.Option(0, "--seed", help="Seed of every random process.")
_VerboseOpt = typer.Option(0, "-v", "--verbose", count=True, help="More output on stderr.")
_QuietOpt = typer.Option(False, "-q", "--quiet", help="Only errors on stderr.")

_LOCATED = re.compile(r"^\S[^\n]*?:\d+:\d+: error: ")
_PREFIXED = re.compile(r"^(?P<where>[^\n]+?): error: (?P<msg>.*)$", re.S)


# --------------------------------------------------------------------------- errors


class OptionError(InputError):
    """An option's value or an output path is unusable; names the option (exit 2)."""

    def __init__(self, option: str, message: str, *, path: str | os.PathLike[str] | None = None) -> None:
        self.option = option
        self.file = None if path is None else os.fspath(path)
        super().__init__(f"{option}: {message}")


def error_lines(err: BaseException | str) -> list[str]:
    """The error as the lines PAD prints: ``pad: error: ...`` or ``file:line:col: error: ...``."""
    text = str(err)
    lines = [ln for ln in text.splitlines() if ln.strip()] or ["error"]
    out = []
    for line in lines:
        if _LOCATED.match(line):
            out.append(line)
        elif line.startswith("pad: error: "):
            out.append(line)
        elif line.startswith("error: "):
            out.append("pad: " + line)
        elif m := _PREFIXED.match(line):
            out.append(f"pad: error: {m['where']}: {m['msg']}")
        else:
            out.append(f"pad: error: {line}")
    return out


def error_json(err: BaseException | str, code: int) -> dict[str, Any]:
    """The JSON object an error prints with ``--json`` (every field present, None when unknown)."""
    first = err.errors[0] if hasattr(err, "errors") and getattr(err, "errors", None) else err
    file = getattr(first, "file", None)
    line = getattr(first, "line", None)
    col = getattr(first, "column", getattr(first, "col", None))
    message = getattr(first, "detail", None)
    if message is None:
        message = str(first).splitlines()[0] if str(first).strip() else "error"
        if m := _PREFIXED.match(message):
            message = m["msg"]
            if file is None and not m["where"].startswith("pad"):
                file = m["where"]
        elif message.startswith("error: "):
            message = message[len("error: "):]
    doc: dict[str, Any] = {"error": message, "file": file, "line": line, "col": col, "exit_code": code}
    many = getattr(err, "errors", None)
    if many and len(many) > 1:
        doc["errors"] = [error_json(e, code) for e in many]
    return doc


def fail(err: BaseException | str, code: int) -> NoReturn:
    """Print ``err`` the one way (stderr lines; JSON on stdout with --json) and exit ``code``."""
    for line in error_lines(err):
        stderr.print(line, markup=False)
    if _json_errors[0]:
        emit_json(error_json(err, code))
    raise typer.Exit(code)


def die(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    """Print one error line on stderr and exit with ``code``."""
    fail(message, code)


def _os_error(err: OSError) -> str:
    name = err.filename if err.filename is not None else ""
    return f"{name}: {err.strerror or err}" if name else str(err.strerror or err)


# --------------------------------------------------------------------------- checks


def check_number(option: str, value: float | int | None, *, minimum: float | None = None,
                 positive: bool = False, maximum: float | None = None) -> None:
    """Reject nan/inf, and values below ``minimum`` (or <= 0 with ``positive``) or above ``maximum``."""
    if value is None:
        return
    if isinstance(value, float) and not math.isfinite(value):
        raise OptionError(option, f"must be a finite number, got {value}")
    if positive and value <= 0:
        raise OptionError(option, f"must be positive, got {value:g}")
    if minimum is not None and value < minimum:
        raise OptionError(option, f"must be at least {minimum:g}, got {value:g}")
    if maximum is not None and value > maximum:
        raise OptionError(option, f"must be at most {maximum:g}, got {value:g}")


def _writable_dir(option: str, path: Path, folder: Path) -> None:
    """``folder`` (an existing directory) accepts new files; tried for real, as root ignores modes."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=".pad-check-", dir=folder)
    except OSError as e:
        raise OptionError(option, f"{path}: cannot write in {folder} ({e.strerror or e})", path=path) from None
    os.close(fd)
    os.unlink(tmp)


def _existing_ancestor(option: str, path: Path) -> Path:
    """The nearest existing ancestor of ``path``, which must be a directory."""
    parent = path.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise OptionError(option, f"{path}: {parent} is not a folder", path=path)
    return parent


def check_writable(option: str, path: Path | None) -> None:
    """``path`` can be written (as a file or a folder): its nearest existing folder takes files."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        _writable_dir(option, p, p)
    else:
        _writable_dir(option, p, _existing_ancestor(option, p))


def check_output_file(option: str, path: Path | None, *, suffixes: tuple[str, ...] = ()) -> None:
    """``path`` can be written as a file: not a folder, the right suffix, a folder that takes files."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise OptionError(option, f"{p} is a folder; give a file name", path=p)
    if suffixes and p.suffix.lower() not in suffixes:
        raise OptionError(option, f"{p}: expected a {' or '.join(suffixes)} file", path=p)
    _writable_dir(option, p, _existing_ancestor(option, p))


def check_output_dir(option: str, path: Path | None, *, empty: bool = False) -> None:
    """``path`` can be written as a folder: absent or a folder (empty with ``empty``) that takes files."""
    if path is None:
        return
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OptionError(option, f"{p} exists and is not a folder", path=p)
    if p.is_dir():
        if empty and any(p.iterdir()):
            raise OptionError(option, f"{p} exists and is not empty", path=p)
        _writable_dir(option, p, p)
    else:
        _writable_dir(option, p, _existing_ancestor(option, p))


def check_input_file(option: str, path: Path | None) -> None:
    """``path`` is an existing, readable file."""
    if path is None:
        return
    p = Path(path)
    if not p.exists():
        raise OptionError(option, f"{p}: no such file", path=p)
    if p.is_dir():
        raise OptionError(option, f"{p} is a folder, not a file", path=p)
    if not os.access(p, os.R_OK):
        raise OptionError(option, f"{p}: cannot read", path=p)


def check_input_dir(option: str, path: Path | None) -> None:
    """``path`` is an existing folder."""
    if path is None:
        return
    p = Path(path)
    if not p.exists():
        raise OptionError(option, f"{p}: no such folder", path=p)
    if not p.is_dir():
        raise OptionError(option, f"{p} is not a folder", path=p)


# --------------------------------------------------------------------------- guard


def _option_name(param: inspect.Parameter) -> str:
    decls = getattr(param.default, "param_decls", None) or ()
    longs = [d for d in decls if d.startswith("--")]
    if longs:
        return longs[0].split("/")[0]
    if decls:
        return decls[0]
    return param.name.upper()


def _is_output(param: inspect.Parameter) -> bool:
    """An output path option: ``-o/--out``, or one whose help says "Write ..."."""
    if not isinstance(param.default, typer.models.OptionInfo):
        return False
    decls = param.default.param_decls or ()
    return "--out" in decls or "-o" in decls or (param.default.help or "").startswith("Write ")


def _outputs(sig: inspect.Signature, kwargs: dict[str, Any]) -> dict[Path, int | None]:
    """Each output path given, with its modification time now (None: absent)."""
    out: dict[Path, int | None] = {}
    for name, param in sig.parameters.items():
        value = kwargs.get(name)
        if isinstance(value, Path) and _is_output(param):
            try:
                out[value] = value.stat().st_mtime_ns
            except OSError:
                out[value] = None
    return out


def _say_where(before: dict[Path, int | None]) -> None:
    """``wrote PATH`` for each output the command wrote without saying so itself."""
    for path, mtime in before.items():
        try:
            now: int | None = path.stat().st_mtime_ns
        except OSError:
            now = None
        if now is not None and now != mtime and not any(str(path) in line for line in _announced):
            info(f"wrote {path}")


def _with_common_params(fn: Callable[..., Any]) -> tuple[inspect.Signature, str, str]:
    """``fn``'s signature plus -v/-q (and --json/--seed when absent); the json and seed names."""
    sig = inspect.signature(fn)
    params = list(sig.parameters.values())
    names = {p.name for p in params}
    json_name = next((p.name for p in params if p.default is JsonOpt), "")
    seed_name = next((p.name for p in params if p.default is SeedOpt), "")
    extra = [("pad_verbose_", int, _VerboseOpt), ("pad_quiet_", bool, _QuietOpt)]
    if not json_name:
        json_name = "pad_json_"
        extra.append((json_name, bool, JsonOpt))
    if not seed_name:
        seed_name = "pad_seed_"
        extra.append((seed_name, int, SeedOpt))
    for name, kind, default in extra:
        if name not in names:
            params.append(inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=kind))
    return sig.replace(parameters=params), json_name, seed_name


def _apply_common(kwargs: dict[str, Any], json_name: str, seed_name: str, own: set[str]) -> None:
    """Merge the root's -v/-q/--json/--seed into the command's and drop the added parameters."""
    verbose = kwargs.pop("pad_verbose_", 0)
    quiet = kwargs.pop("pad_quiet_", False)
    if quiet:
        verbosity.level = -1
    elif verbose:
        verbosity.level = max(verbosity.level, 0) + verbose
    as_json = bool(kwargs.get(json_name)) or root.json
    _json_errors[0] = as_json
    if json_name in own:
        kwargs[json_name] = as_json
    else:
        kwargs.pop(json_name, None)
    if root.seed is not None and seed_name in kwargs:
        ctx = get_current_context(silent=True)
        source = ctx.get_parameter_source(seed_name) if ctx is not None else None
        if source in (None, ParameterSource.DEFAULT):
            kwargs[seed_name] = root.seed
    if seed_name not in own:
        kwargs.pop(seed_name, None)


def _check_params(sig: inspect.Signature, kwargs: dict[str, Any]) -> None:
    """What holds for every command: finite numbers, outputs that can be written."""
    for name, param in sig.parameters.items():
        value = kwargs.get(name)
        if isinstance(value, float):
            check_number(_option_name(param), value)
        elif isinstance(value, list) and value and isinstance(value[0], float):
            for v in value:
                check_number(_option_name(param), v)
        elif isinstance(value, Path) and _is_output(param):
            check_writable(_option_name(param), value)


def guard(fn: F) -> F:
    """Wrap a command: the shared options, the shared checks, and one way to fail (module docstring)."""
    if getattr(fn, "__pad_guarded__", False):
        return fn
    own = set(inspect.signature(fn).parameters)
    sig, json_name, seed_name = _with_common_params(fn)

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        outputs: dict[Path, int | None] = {}
        try:
            _apply_common(kwargs, json_name, seed_name, own)
            _check_params(sig, kwargs)
            outputs = _outputs(sig, kwargs)
            _announced.clear()
            result = fn(*args, **kwargs)
            _say_where(outputs)
            return result
        except typer.Exit as done:
            if done.exit_code in (EXIT_OK, EXIT_NEGATIVE):  # an answer, maybe written: say where
                _say_where(outputs)
            raise
        except (typer.Abort, SystemExit):
            raise
        except PadError as err:
            fail(err, err.exit_code)
        except KeyboardInterrupt:
            fail("interrupted", EXIT_INTERRUPTED)
        except MemoryError:
            fail("out of memory", EXIT_ENGINE)
        except OSError as err:  # a path the checks could not foresee (it changed, a device is full)
            if os.environ.get("PAD_DEBUG"):
                raise
            fail(_os_error(err), EXIT_BAD_INPUT if err.filename is not None else EXIT_ENGINE)
        except Exception as err:  # a bug of ours: still one line, no traceback unless asked
            if os.environ.get("PAD_DEBUG"):
                raise
            fail(f"internal error: {type(err).__name__}: {err} (set PAD_DEBUG=1 for a traceback)", EXIT_ENGINE)

    wrapper.__signature__ = sig  # type: ignore[attr-defined]
    wrapper.__annotations__ = {**getattr(fn, "__annotations__", {}),
                               **{p.name: p.annotation for p in sig.parameters.values() if p.name not in own}}
    wrapper.__pad_guarded__ = True  # type: ignore[attr-defined]
    return wrapper  # type: ignore[return-value]


# --------------------------------------------------------------------------- output


def emit_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    sys.stdout.write(json.dumps(obj, indent=None, sort_keys=False, default=json_default) + "\n")
    sys.stdout.flush()


def json_default(o: Any) -> Any:
    """JSON encoder fallback: numpy scalars and arrays, paths."""
    if type(o).__module__ == "numpy":
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    if hasattr(o, "__fspath__"):
        return os.fspath(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def info(message: str) -> None:
    """A progress/info line on stderr unless -q."""
    if message.startswith("wrote "):
        _announced.append(message)
    if verbosity.level >= 0:
        stderr.print(message, markup=False)


def debug(message: str) -> None:
    """A line on stderr only with -v."""
    if verbosity.level > 0:
        stderr.print(message, markup=False)


def end_live(console: Console) -> None:
    """End a finished rich Live/Progress display with a newline (rich adds one only on terminals)."""
    if not console.is_terminal:
        console.line()


def said_where(path: str | os.PathLike[str]) -> None:
    """Note that the command named ``path`` in its own output (the guard then does not repeat it)."""
    _announced.append(f"wrote {os.fspath(path)}")


def wrote(what: str, path: str | os.PathLike[str]) -> None:
    """Say where a command wrote (unless -q): ``wrote PATH (what)``."""
    info(f"wrote {os.fspath(path)}" + (f" ({what})" if what else ""))
