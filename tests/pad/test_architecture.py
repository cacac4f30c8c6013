"""The import direction docs/architecture.md states: domains <- planner <- perception, learning <- executor <- pad."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("domains", "planner", "perception", "learning", "robots", "executor", "pad")
ALLOWED = {
    "domains": set(),
    "planner": {"domains"},
    "perception": {"domains", "planner"},
    "learning": {"domains", "planner", "perception"},
    "robots": set(),
    "executor": {"domains", "planner", "perception", "learning", "robots"},
    "pad": set(PACKAGES),
}


def _imported_packages(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names & set(PACKAGES)


def test_packages_import_only_in_the_stated_direction() -> None:
    bad = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            wrong = _imported_packages(path) - ALLOWED[package] - {package}
            if wrong:
                bad.append(f"{path.relative_to(ROOT)} imports {', '.join(sorted(wrong))}")
    assert not bad, bad


def test_benchmarks_and_libraries_never_import_pad() -> None:
    for folder in ("benchmarks", *[p for p in PACKAGES if p != "pad"]):
        for path in (ROOT / folder).rglob("*.py"):
            assert "pad" not in _imported_packages(path), path
