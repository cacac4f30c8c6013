"""The shape every paper-table protocol exposes, so `pad reproduce` can run it in parallel.

Trials are independent and carry their own seed: results for a seed do not depend on how many
workers ran them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class Table:
    """One reproducible paper table."""

    name: str
    #: (quick, seed) -> picklable trial specs, each carrying its own seed.
    trials: Callable[[bool, int], list[Any]]
    #: spec -> picklable, JSON-able result; a module-level, pure, deterministic function.
    run: Callable[[Any], Any]
    #: results (in trial order) -> JSON-able summary, including a "markdown" entry.
    summarize: Callable[[list[Any]], dict[str, Any]]
    #: (summary, out_dir) -> PNG paths written.
    plot: Callable[[dict[str, Any], Path], list[Path]]
