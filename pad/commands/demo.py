"""`pad demo`: the whole pipeline on the paper's scenario."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add `pad demo` to `app`."""
