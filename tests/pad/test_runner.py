from __future__ import annotations

import zlib

import pytest

from domains.errors import InputError
from pad import runner


def _ordered(pairs) -> list:
    out: dict[int, object] = dict(pairs)
    return [out[i] for i in range(len(out))]


def test_results_identical_whatever_the_number_of_workers() -> None:
    specs = [f"trial-{i}".encode() for i in range(12)]
    serial = _ordered(runner.run_trials(zlib.crc32, specs, workers=1))
    parallel = _ordered(runner.run_trials(zlib.crc32, specs, workers=2))
    assert serial == parallel == [zlib.crc32(s) for s in specs]


def test_unknown_table_lists_known_ones() -> None:
    with pytest.raises(InputError, match="known: table1"):
        runner.load_table("table9")


@pytest.mark.slow
def test_ray_results_match_local_processes() -> None:
    pytest.importorskip("ray", reason="the ray extra is not installed")
    import ray

    specs = [f"trial-{i}".encode() for i in range(6)]
    table = runner.load_table("table5")
    t5 = table.trials(True, 0)[:1]
    try:
        via_ray = _ordered(runner.run_trials(zlib.crc32, specs, ray_address="local"))
        # A real protocol's trial function (a method of the table), as `pad reproduce --ray` runs it.
        t5_ray = _ordered(runner.run_trials(table.run, t5, ray_address="local"))
    finally:
        ray.shutdown()
    assert via_ray == [zlib.crc32(s) for s in specs]
    assert t5_ray == [table.run(s) for s in t5]


def test_workers_exit_when_the_process_that_started_them_is_killed(tmp_path) -> None:
    # A `pad reproduce` killed by a signal must not leave its workers burning the cores.
    import os
    import signal
    import subprocess
    import sys
    import textwrap
    import time

    pid_file = tmp_path / "worker.pid"
    script = textwrap.dedent(f"""
        import os, time
        from pad.runner import worker_pool
        if __name__ == "__main__":
            pool = worker_pool(1)
            pool.submit(os.getpid).result()
            open({str(pid_file)!r}, "w").write(str(pool.submit(os.getpid).result()))
            pool.submit(time.sleep, 60)
            time.sleep(60)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        for _ in range(600):
            if pid_file.exists() and pid_file.read_text():
                break
            time.sleep(0.1)
        worker = int(pid_file.read_text())
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(10)
        for _ in range(100):
            try:
                os.kill(worker, 0)
            except ProcessLookupError:
                return
            time.sleep(0.1)
        os.kill(worker, signal.SIGKILL)
        raise AssertionError("the worker outlived its killed parent by 10 s")
    finally:
        if parent.poll() is None:
            parent.kill()
