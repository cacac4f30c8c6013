"""Fast Downward, bundled with up-fast-downward, run component by component.

The translator (``python -m fast_downward.translate``) and the search binary are called
directly, as FD's driver calls them, without the driver process in between (one Python
start-up less per run). The search configurations are FD's own aliases, read from the
driver's ``aliases`` module, so ``lama-first`` here is exactly ``fast-downward.py --alias
lama-first``. Exit codes per fast-downward.org's exit-code table.
"""

from __future__ import annotations

import importlib.util
import os
import signal
import subprocess
import sys
import threading
import time
from functools import lru_cache
from pathlib import Path

from domains.errors import BackendMissing, EngineError
from planner.status import RawResult, Status, read_steps

#: PAD's own configuration: lazy greedy best-first search, FF with preferred operators.
PAD_SEARCH = ["--evaluator", "h=ff()", "--search", "lazy_greedy([h], preferred=[h])"]
OPTIMAL_SEARCH = ["--search", "astar(lmcut())"]
UNSOLVABLE = (10, 11, 12)  # translator or search proved (or gave up on) the task
OUT_OF_TIME = (21, 23, 24)
OUT_OF_MEMORY = (20, 22)
PLAN_FOUND = (0, 1, 2, 3)


def downward_dir() -> Path | None:
    """The ``downward`` folder of up-fast-downward, located without importing the package."""
    spec = importlib.util.find_spec("up_fast_downward")
    if spec is None or not spec.submodule_search_locations:
        return None
    for folder in spec.submodule_search_locations:
        path = Path(folder) / "downward"
        if (path / "fast-downward.py").is_file():
            return path
    return None


def _require() -> Path:
    root = downward_dir()
    if root is None:
        raise BackendMissing("planner 'fast-downward' is not installed; install it with: pip install up-fast-downward")
    return root


def driver() -> Path:
    """The ``fast-downward.py`` driver (what benchmarks call as the reference)."""
    return _require() / "fast-downward.py"


@lru_cache(maxsize=1)
def _aliases() -> dict[str, list[str]]:
    """FD's alias table, loaded from the driver's ``aliases`` module under a private package name."""
    folder = _require() / "driver"
    name = "pad_fast_downward_driver"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, folder / "__init__.py",
                                                      submodule_search_locations=[str(folder)])
        assert spec is not None and spec.loader is not None
        package = importlib.util.module_from_spec(spec)
        sys.modules[name] = package
        spec.loader.exec_module(package)
    module = importlib.import_module(f"{name}.aliases")
    return dict(module.ALIASES)


def alias(name: str, *, unit_cost: bool) -> list[str]:
    """The search options of FD's alias ``name`` (its ``--if-unit-cost`` branch chosen here)."""
    options = list(_aliases()[name])
    if "--if-unit-cost" not in options:
        return options
    out: list[str] = []
    keep = True
    for opt in options:
        if opt in ("--if-unit-cost", "--if-non-unit-cost", "--always"):
            keep = opt == "--always" or (opt == "--if-unit-cost") == unit_cost
            continue
        if keep:
            out.append(opt)
    return out


def _run(cmd: list[str], cwd: Path, timeout: float, *, stdin: Path | None = None,
         env: dict[str, str] | None = None) -> tuple[int | None, str]:
    """Run a command in its own session; (exit code, or None when killed at the time-out; output)."""
    handle = stdin.open("rb") if stdin is not None else subprocess.DEVNULL
    try:
        proc = subprocess.Popen(cmd, cwd=cwd, stdin=handle, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                start_new_session=True, env=env)
        try:
            out, _ = proc.communicate(timeout=max(timeout, 0.01))
            return proc.returncode, out.decode("utf-8", "replace")
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate()
            return None, (out or b"").decode("utf-8", "replace")
    finally:
        if stdin is not None:
            handle.close()  # type: ignore[union-attr]


def translate(folder: Path, timeout: float) -> tuple[Status | None, str]:
    """``domain.pddl`` + ``problem.pddl`` in ``folder`` -> ``output.sas``; a status when it ends the run."""
    root = _require()
    build = str(root / "builds" / "release" / "bin")
    if threading.active_count() == 1:
        code, log = _translate_forked(folder, timeout, build)
    else:  # forking a threaded process is unsafe: a fresh interpreter instead
        env = dict(os.environ)
        # the driver puts the translator's build folder first on the path; so do we
        env["PYTHONPATH"] = build + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        cmd = [sys.executable, "-m", "fast_downward.translate", *_TRANSLATE_ARGS]
        code, log = _run(cmd, folder, timeout, env=env)
    if code is None or code in OUT_OF_TIME:
        return Status.TIMEOUT, log
    if code == 0:
        return None, log
    if code in UNSOLVABLE:
        return Status.UNSOLVABLE, log
    if code in OUT_OF_MEMORY:
        raise EngineError("fast-downward's translator ran out of memory")
    last = [x for x in log.splitlines() if x.strip()][-2:]
    raise TranslatorRejected(f"fast-downward's translator failed (exit {code}): {' | '.join(last)}")


_TRANSLATE_ARGS = ["domain.pddl", "problem.pddl", "--sas-file", "output.sas"]


def _translate_forked(folder: Path, timeout: float, build: str) -> tuple[int | None, str]:
    """The translator alone in a forked copy of this process (no interpreter start-up)."""
    log_path = folder / "translate.log"
    pid = os.fork()
    if pid == 0:  # the child: run FD's translator module as its __main__, exit with its code
        exit_code = 30
        try:
            os.setpgid(0, 0)
            os.chdir(folder)
            fd = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
            os.dup2(fd, 1)
            os.dup2(fd, 2)
            sys.stdout = sys.stderr = open(fd, "w", buffering=1, closefd=False)  # noqa: SIM115
            exit_code = _translate_here(build, _TRANSLATE_ARGS)
        except BaseException:  # noqa: BLE001 - reported in the log, the exit code says it failed
            import traceback

            traceback.print_exc()
        finally:
            sys.stdout.flush()
            os._exit(exit_code)
    _own_group(pid)
    code = _wait(pid, time.monotonic() + timeout)
    log = log_path.read_text(encoding="utf-8", errors="replace") if log_path.exists() else ""
    return code, log


def search(folder: Path, options: list[str], timeout: float, *, anytime: bool = False) -> RawResult:
    """Search ``output.sas`` in ``folder``; the plan of an anytime search is its last (best) one."""
    binary = _require() / "builds" / "release" / "bin" / "downward"
    for old in folder.glob("sas_plan*"):
        old.unlink()
    t0 = time.perf_counter()
    code, log = _run([str(binary), *options, "--internal-plan-file", "sas_plan"], folder, timeout,
                     stdin=folder / "output.sas")
    return search_result(folder, code, log, time.perf_counter() - t0, anytime=anytime)


def search_result(folder: Path, code: int | None, log: str, elapsed: float, *, anytime: bool = False) -> RawResult:
    """What a search that ended with ``code`` (None: killed at the time-out) left in ``folder``."""
    plans = sorted(folder.glob("sas_plan.*"), key=lambda p: int(p.suffix[1:]) if p.suffix[1:].isdigit() else -1)
    plan = folder / "sas_plan" if (folder / "sas_plan").exists() else (plans[-1] if plans else None)
    if anytime and plans:
        # a plan cut short by the kill has no final '; cost' line: take the last complete one
        complete = [p for p in plans if "; cost" in p.read_text(encoding="utf-8")]
        plan = complete[-1] if complete else None
    if plan is not None and (code is None or code in PLAN_FOUND or code in OUT_OF_TIME or anytime):
        text = plan.read_text(encoding="utf-8")
        if "; cost" in text:
            return RawResult(Status.SOLVED, read_steps(text), elapsed, log)
    if code is None or code in OUT_OF_TIME:
        return RawResult(Status.TIMEOUT, (), elapsed, log)
    if code in UNSOLVABLE:
        return RawResult(Status.UNSOLVABLE, (), elapsed, log)
    if code in OUT_OF_MEMORY:
        raise EngineError("fast-downward ran out of memory")
    last = [x for x in log.splitlines() if x.strip()][-2:]
    raise EngineError(f"fast-downward's search failed (exit {code}): {' | '.join(last)}")


class TranslatorRejected(EngineError):
    """Fast Downward's translator refused the input (exit 30/31): the caller may write it otherwise."""


def forking_is_safe() -> bool:
    """Whether this process may fork (a threaded process may not: locks held by other threads)."""
    return threading.active_count() == 1


class Run:
    """Fast Downward's translator, then its search, in one forked child started now.

    The child runs the translator module as its ``__main__`` (as ``python -m`` would, without a
    second interpreter start-up) and then becomes the search binary (``execv``), reading
    ``output.sas``; ``finish`` waits for it until the time-out and reads what it left. Only in
    a process without threads (``forking_is_safe``).
    """

    def __init__(self, folder: Path, options: list[str], timeout: float, *, domain: str = "domain.pddl",
                 problem: str = "problem.pddl", anytime: bool = False) -> None:
        root = _require()
        build = root / "builds" / "release" / "bin"
        self.folder, self.anytime = folder, anytime
        self.owns_folder = False  # remove the folder when done (a speculative run's own)
        self.started = time.perf_counter()
        self.deadline = time.monotonic() + timeout
        for old in folder.glob("sas_plan*"):
            old.unlink()
        self.pid = os.fork()
        if self.pid == 0:
            _child(folder, str(build), str(build / "downward"), [domain, problem, "--sas-file", "output.sas"], options,
                   timeout)
        _own_group(self.pid)

    def cancel(self) -> None:
        """Stop the child (and what it started)."""
        if self.pid:
            _kill(self.pid)
            try:
                os.waitpid(self.pid, 0)
            except ChildProcessError:
                pass
            self.pid = 0
        self._close()

    def _close(self) -> None:
        if self.owns_folder:
            import shutil

            shutil.rmtree(self.folder, ignore_errors=True)

    def finish(self) -> RawResult:
        """The run's result once the child ends, or a time-out at the deadline."""
        try:
            return self._finish()
        finally:
            self._close()

    def _finish(self) -> RawResult:
        code = _wait(self.pid, self.deadline)
        self.pid = 0
        log_path = self.folder / "run.log"
        log = log_path.read_text(encoding="utf-8", errors="replace") if log_path.exists() else ""
        elapsed = time.perf_counter() - self.started
        stopped = self.folder / "translate.code"
        if stopped.exists():  # the translator ended the run
            tcode = int(stopped.read_text() or "30")
            if tcode in OUT_OF_TIME:
                return RawResult(Status.TIMEOUT, (), elapsed, log)
            if tcode in UNSOLVABLE:
                return RawResult(Status.UNSOLVABLE, (), elapsed, log)
            if tcode in OUT_OF_MEMORY:
                raise EngineError("fast-downward's translator ran out of memory")
            last = [x for x in log.splitlines() if x.strip()][-2:]
            raise TranslatorRejected(f"fast-downward's translator failed (exit {tcode}): {' | '.join(last)}")
        if code is None and not (self.folder / "output.sas").exists():
            return RawResult(Status.TIMEOUT, (), elapsed, log)
        return search_result(self.folder, code, log, elapsed, anytime=self.anytime)


def _own_group(pid: int) -> None:
    """Put a forked child in a process group of its own, from the parent's side as well: a kill
    at the deadline may come before the child has run a line (both sides call setpgid)."""
    try:
        os.setpgid(pid, pid)
    except (PermissionError, ProcessLookupError):  # the child did it first, or has already ended
        pass


def _kill(pid: int) -> None:
    for kill, target in ((os.killpg, pid), (os.kill, pid)):
        try:
            kill(target, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _wait(pid: int, deadline: float) -> int | None:
    """The child's exit code, or None after killing it at the deadline (or on an interrupt)."""
    try:
        return _poll(pid, deadline)
    except BaseException:  # Ctrl-C reaches only PAD's process group: the child goes with it
        _kill(pid)
        os.waitpid(pid, 0)
        raise


def _poll(pid: int, deadline: float) -> int | None:
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            return os.waitstatus_to_exitcode(status)
        if time.monotonic() > deadline:
            _kill(pid)
            os.waitpid(pid, 0)
            return None
        time.sleep(0.005)


def _child(folder: Path, build: str, binary: str, translate_args: list[str], options: list[str],
           timeout: float) -> None:
    """The forked child of a Run: translate, then exec the search (never returns)."""
    code = 30
    try:
        os.setpgid(0, 0)
        # the parent kills the child at the deadline; a CPU limit a little beyond it ends the
        # child (and the search it becomes) should the parent itself be killed first
        import resource

        limit = int(min(timeout, 1e9)) + 10
        try:
            resource.setrlimit(resource.RLIMIT_CPU, (limit, limit + 1))
        except (ValueError, OSError):  # a lower hard limit is set already: it stays
            pass
        os.chdir(folder)
        fd = os.open("run.log", os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        sys.stdout = sys.stderr = open(fd, "w", buffering=1, closefd=False)  # noqa: SIM115
        code = _translate_here(build, translate_args)
        sys.stdout.flush()
        if code == 0:
            os.dup2(os.open("output.sas", os.O_RDONLY), 0)
            os.execv(binary, [binary, *options, "--internal-plan-file", "sas_plan"])
    except BaseException:  # noqa: BLE001 - reported in the log; the code file says the run failed
        import traceback

        traceback.print_exc()
    try:
        with open("translate.code", "w") as fh:  # noqa: PTH123
            fh.write(str(code))
        sys.stdout.flush()
    finally:
        os._exit(1)


#: The collector's thresholds in the translator's process (Python's default: 700, 10, 10).
TRANSLATOR_GC = (100_000, 50, 100)


def _translate_here(build: str, args: list[str]) -> int:
    """Run FD's translator module in this (forked) process as ``python -m`` would; its exit code.

    The translator builds a large graph of objects that live until it ends; with the default
    thresholds the cyclic collector traverses that graph again and again (a fifth to a quarter
    of the translator's CPU on the larger IPC tasks, e.g. snake, tetris). Here it runs rarely,
    and what the process had before the fork is frozen out of it (never traversed, its pages
    stay shared with the parent). The output file is the same.
    """
    import gc
    import runpy

    gc.freeze()
    gc.set_threshold(*TRANSLATOR_GC)
    sys.path.insert(0, build)
    sys.argv = ["translate", *args]
    try:
        runpy.run_module("fast_downward.translate", run_name="__main__", alter_sys=True)
    except SystemExit as stop:
        return stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    return 0
