from __future__ import annotations

import os
import stat
from pathlib import Path

from domains.files import write_atomic


def test_new_file_gets_the_umask_mode_not_mkstemp_0600(tmp_path: Path) -> None:
    umask = os.umask(0o022)
    try:
        path = write_atomic(tmp_path / "out.txt", "hello")
    finally:
        os.umask(umask)
    assert path.read_text() == "hello"
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


def test_rewrite_keeps_the_existing_mode_and_leaves_no_temp_file(tmp_path: Path) -> None:
    path = tmp_path / "plan.pddl"
    path.write_text("old")
    path.chmod(0o640)
    write_atomic(path, b"new")
    assert path.read_bytes() == b"new"
    assert stat.S_IMODE(path.stat().st_mode) == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["plan.pddl"]
