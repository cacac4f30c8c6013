"""The repository's own text files: no unresolved merge-conflict markers, no reference outside it."""

from __future__ import annotations

import os
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SKIP = {".venv", ".git", "__pycache__", "node_modules", ".mypy_cache", ".ruff_cache", ".pytest_cache"}
SUFFIXES = {".py", ".md", ".toml", ".pddl", ".txt", ".cfg", ".yml", ".yaml", ".html", ".sh"}
MARKER = re.compile(r"^(<{7}|>{7})( |$)|^={7}$", re.MULTILINE)


def test_no_conflict_markers() -> None:
    bad = []
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if d not in SKIP and not d.startswith("pad-")]  # pad-* : run outputs
        for name in files:
            path = Path(folder, name)
            if path.suffix not in SUFFIXES:
                continue
            text = path.read_text(encoding="utf-8", errors="replace")
            if m := MARKER.search(text):
                bad.append(f"{path.relative_to(ROOT)}:{text.count(chr(10), 0, m.start()) + 1}")
    assert not bad, f"merge-conflict markers in {bad}"


OUTSIDE = re.compile(r"\b(CONTRACTS|DESIGN|PAPER)\.md\b|/work/(shared|helpers|wt)\b")


def test_no_text_refers_to_files_outside_the_repository() -> None:
    # The repository stands alone: docs, --help texts, reports and tests cite only its own files.
    bad = []
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if d not in SKIP and not d.startswith("pad-")]
        for name in files:
            path = Path(folder, name)
            if path.suffix not in SUFFIXES or path == Path(__file__):
                continue
            text = path.read_text(encoding="utf-8", errors="replace")
            for m in OUTSIDE.finditer(text):
                bad.append(f"{path.relative_to(ROOT)}:{text.count(chr(10), 0, m.start()) + 1}: {m.group(0)}")
    assert not bad, bad


def _slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_links_of_the_readme_and_docs_resolve() -> None:
    bad = []
    for md in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for m in re.finditer(r"\]\(([^)\s]+)\)", md.read_text(encoding="utf-8")):
            target = m.group(1)
            if target.startswith(("http:", "https:", "mailto:")):
                continue
            path, _, fragment = target.partition("#")
            linked = (md.parent / path) if path else md
            if not linked.exists():
                bad.append(f"{md.relative_to(ROOT)}: {target}: no such file")
            elif fragment and linked.suffix == ".md":
                headings = re.findall(r"^#+ (.*)$", linked.read_text(encoding="utf-8"), flags=re.M)
                if fragment not in {_slug(h) for h in headings}:
                    bad.append(f"{md.relative_to(ROOT)}: {target}: no such heading")
    assert not bad, bad
