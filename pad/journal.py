"""An append-only log of finished trials, so a long `pad reproduce` run can stop and go on.

One JSON line per finished trial after a header line naming the run (table, --quick, seed,
the trial specs' digest). Lines are flushed and synced as trials finish: a run killed part
way loses at most the trial being written, whose torn line is ignored on resume.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from domains.errors import InputError
from domains.files import write_atomic

FORMAT = "pad.trials/1"


def header(table: str, *, quick: bool, seed: int, specs: Sequence[Any]) -> dict[str, Any]:
    """What identifies a run: a journal is only resumed by the same run."""
    digest = hashlib.sha256("\n".join(repr(s) for s in specs).encode()).hexdigest()[:16]
    return {"format": FORMAT, "table": table, "quick": quick, "seed": seed, "trials": len(specs), "specs": digest}


class Journal:
    """Trials finished so far (``done``: index -> JSON-decoded result) and where to add more."""

    def __init__(
        self, path: Path, head: dict[str, Any], *, resume: bool, default: Callable[[Any], Any] | None = None
    ) -> None:
        self.path = path
        self.default = default
        self.done: dict[int, Any] = {}
        if resume and path.exists():
            self.done, torn = _read(path, head)
            if torn:  # drop the torn line before appending after it
                write_atomic(path, "".join(
                    json.dumps(x) + "\n"
                    for x in [head, *({"index": i, "result": r} for i, r in self.done.items())]
                ))
        else:  # a fresh run starts a fresh journal (replacing an old one in one rename)
            write_atomic(path, json.dumps(head) + "\n")
        self._fh = path.open("a", encoding="utf-8")

    def add(self, index: int, result: Any) -> Any:
        """Log one finished trial; returns the result as a resumed run would read it back."""
        line = json.dumps({"index": index, "result": result}, default=self.default)
        self._fh.write(line + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        decoded = json.loads(line)["result"]
        self.done[index] = decoded
        return decoded

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> Journal:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _read(path: Path, head: dict[str, Any]) -> tuple[dict[int, Any], bool]:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: cannot read the trial journal ({err})") from None
    try:
        found = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        found = None
    if found != head:
        want = ", ".join(f"{k}={head[k]}" for k in ("table", "quick", "seed", "trials", "specs"))
        raise InputError(
            f"{path}:1:1: error: journal of another run (want {want}); drop --resume to start over"
        )
    done: dict[int, Any] = {}
    for n, line in enumerate(lines[1:], start=2):
        try:
            entry = json.loads(line)
            index = int(entry["index"])
            result = entry["result"]
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            if n == len(lines):  # torn by a kill while it was written: that trial runs again
                return done, True
            raise InputError(f"{path}:{n}:1: error: not a trial entry") from None
        if not 0 <= index < head["trials"]:
            raise InputError(f"{path}:{n}:1: error: trial index {index} outside 0..{head['trials'] - 1}")
        done[index] = result
    return done, False
