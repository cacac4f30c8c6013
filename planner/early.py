"""Fast Downward started on ``pad plan``'s files the moment the process starts.

``pad plan D P`` with the default engine and search first runs Fast Downward's ``lama-first``
on the files as written (``FastDownward.speculate``). Started from the command line's words,
before the CLI and the planner are imported, the run gains the whole start-up of the command:
the translator works on one core while the other imports PAD and reads the task. ``plan``
then claims the run (same files, the default engine and search) or it is cancelled; a process
that ends without claiming it cancels it on exit.

This module imports only the standard library and ``planner.fast_downward``.
"""

from __future__ import annotations

import math
import re
import shutil
import tempfile
import time
from pathlib import Path

from planner import fast_downward as fd

_ROOT_FLAGS = {"-q", "--quiet", "-v", "--verbose", "--json"}
_PLAN_FLAGS = _ROOT_FLAGS | {"--optimise", "--no-optimise"}
_PLAN_VALUES = {"-o", "--out", "--seed", "--timeout", "--planner"}
_DEFAULT_TIMEOUT = 60.0  # pad plan's --timeout default

_started: tuple[Path, Path, fd.Run] | None = None


def plan_words(argv: list[str]) -> tuple[Path, Path, float] | None:
    """(domain, problem, timeout) when ``argv`` (without the program) is a ``pad plan`` with the
    default engine and search; None for anything else, or anything this reading is unsure of."""
    i = 0
    while i < len(argv) and argv[i].startswith("-"):
        word = argv[i]
        if word == "--seed":
            i += 2
        elif word in _ROOT_FLAGS or re.fullmatch(r"-v+|--seed=.*", word):
            i += 1
        else:
            return None
    if i >= len(argv) or argv[i] != "plan":
        return None
    positional: list[str] = []
    values: dict[str, str] = {}
    rest = argv[i + 1:]
    j = 0
    while j < len(rest):
        word = rest[j]
        name, eq, value = word.partition("=")
        if name in _PLAN_VALUES and word.startswith("--") and eq:
            values[name], j = value, j + 1
        elif word in _PLAN_VALUES and j + 1 < len(rest):
            values[word], j = rest[j + 1], j + 2
        elif word in _PLAN_FLAGS or re.fullmatch(r"-v+", word):
            j += 1
        elif word.startswith("-") or word == "":
            return None  # --optimal, --anytime, --help, or an option this reading does not know
        else:
            positional.append(word)
            j += 1
    if len(positional) != 2 or values.get("--planner", "fast-downward") != "fast-downward":
        return None
    try:
        timeout = float(values.get("--timeout", _DEFAULT_TIMEOUT))
    except ValueError:
        return None
    domain, problem = Path(positional[0]), Path(positional[1])
    if not (math.isfinite(timeout) and timeout > 0 and domain.is_file() and problem.is_file()):
        return None
    return domain, problem, timeout


def is_pad_command(argv0: str) -> bool:
    """Whether ``argv0`` (``sys.argv[0]``) is the ``pad`` command or ``python -m pad``, not
    another program (a test runner) that imports PAD."""
    main = Path(argv0)
    return main.name == "pad" or (main.name == "__main__.py" and main.parent.name == "pad")


def start(argv: list[str]) -> None:
    """Start Fast Downward when ``argv`` (``sys.argv``) is the pad command running a default
    ``pad plan`` (nothing otherwise)."""
    global _started
    words = plan_words(argv[1:]) if argv and is_pad_command(argv[0]) else None
    if words is None or _started is not None or not fd.forking_is_safe() or fd.downward_dir() is None:
        return
    domain, problem, timeout = words
    folder = Path(tempfile.mkdtemp(prefix="pad-fd-"))
    try:
        run = fd.Run(folder, fd.alias("lama-first", unit_cost=True), timeout,
                     domain=str(domain.resolve()), problem=str(problem.resolve()))
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    run.owns_folder = True
    _started = (domain.resolve(), problem.resolve(), run)
    import atexit

    atexit.register(cancel)


def claim(domain: Path, problem: Path, timeout: float) -> fd.Run | None:
    """The run started on these files, its deadline ``timeout`` s from now; None (and the run,
    if any, cancelled) when none was started on them."""
    global _started
    started, _started = _started, None
    if started is None:
        return None
    d, p, run = started
    if (d, p) != (Path(domain).resolve(), Path(problem).resolve()):
        run.cancel()
        return None
    run.deadline = min(run.deadline, time.monotonic() + timeout)
    return run


def cancel() -> None:
    """Stop an unclaimed run (at exit, or when the command turns out not to use it)."""
    global _started
    started, _started = _started, None
    if started is not None:
        started[2].cancel()
