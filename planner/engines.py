"""Planning engines behind one registry (name -> factory), each a small stateful wrapper.

``fast-downward`` and ``pyperplan`` run the bundled planners in subprocesses on PDDL text we
write (so a time-out can always be enforced); every other unified-planning OneshotPlanner is
reached through unified-planning, in a child process too.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from domains.errors import BackendMissing, EngineError, InputError
from planner import fast_downward as fd
from planner.status import RawResult, Search, Status, read_steps

STRIPS = (":strips", ":typing", ":action-costs")
ADL = STRIPS + (
    ":negative-preconditions", ":disjunctive-preconditions", ":equality", ":existential-preconditions",
    ":universal-preconditions", ":conditional-effects", ":either",
)


class Engine:
    """A planner wrapper: ``features`` it takes, ``installed()``, ``solve(domain, problem, timeout)``."""

    name = ""
    features: tuple[str, ...] = ()
    install_hint = ""

    def installed(self) -> bool:
        """Whether the engine can run here."""
        raise NotImplementedError

    def solve(self, domain_text: str, problem_text: str, timeout: float, *, costs: bool = False,
              mode: Search = Search.FIRST, constrained: bool = False) -> RawResult:
        """Solve a classical task given as PDDL text within ``timeout`` seconds.

        ``costs``: the task minimises ``total-cost``; ``mode``: the first plan, an optimal one,
        or improving plans until the time-out; ``constrained``: the task carries PAD's
        compiled trajectory-constraint monitors. Engines ignore what they cannot use.
        """
        raise NotImplementedError


def _run(cmd: list[str], cwd: Path, timeout: float, *, pythonpath: str | None = None) -> tuple[int | None, str]:
    """Run a command in its own process group; (exit code or None on time-out, output).

    At the time-out the group gets SIGTERM (a child may end what it started in other sessions,
    as planner.up_runner does), then SIGKILL 3 s later.
    """
    env = None
    if pythonpath is not None:
        env = dict(os.environ)
        env["PYTHONPATH"] = pythonpath + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env=env)
    try:
        out, _ = proc.communicate(timeout=timeout)
        return proc.returncode, out
    except subprocess.TimeoutExpired:
        pass
    for sig, grace in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            out, _ = proc.communicate(timeout=grace)
            return None, out or ""
        except subprocess.TimeoutExpired:
            continue
    # something outside the group still holds the pipe: stop reading it
    for stream in (proc.stdout, proc.stderr):
        if stream is not None:
            stream.close()
    proc.wait()
    return None, ""


class FastDownward(Engine):
    """Fast Downward (bundled with up-fast-downward), translator and search called directly.

    First plan: FD's ``lama-first``, or PAD's lazy greedy FF search for tasks carrying PAD's
    constraint monitors (the assembly tasks, where ``lama-first`` is slow on large problems).
    ``OPTIMAL``: that first plan, then A* with LM-cut on the time left. ``ANYTIME``: FD's
    ``lama`` (iterated searches), the last plan found before the time-out.
    """

    name = "fast-downward"
    features = ADL + (":derived-predicates",)
    install_hint = "pip install up-fast-downward"

    def installed(self) -> bool:
        """Whether the Fast Downward driver is present."""
        return fd.downward_dir() is not None

    def solve(self, domain_text: str, problem_text: str, timeout: float, *, costs: bool = False,
              mode: Search = Search.FIRST, constrained: bool = False) -> RawResult:
        """Translate once, then search as ``mode`` asks, all within ``timeout`` seconds."""
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="pad-fd-") as tmp:
            d = Path(tmp)
            (d / "domain.pddl").write_text(domain_text, encoding="utf-8")
            (d / "problem.pddl").write_text(problem_text, encoding="utf-8")
            result = self.first(d, timeout, costs=costs, mode=mode, constrained=constrained)
            left = timeout - (time.perf_counter() - t0)
            if mode is Search.OPTIMAL and result.status is Status.SOLVED and left > 0.5:
                try:
                    best = fd.search(d, fd.OPTIMAL_SEARCH, left)
                except EngineError:  # e.g. LM-cut does not take conditional effects: keep the first plan
                    best = result
                if best.status is Status.SOLVED:
                    result = best
            return dataclasses.replace(result, time_s=time.perf_counter() - t0)

    @staticmethod
    def options(*, costs: bool = False, mode: Search = Search.FIRST, constrained: bool = False) -> list[str]:
        """The search options of the first (or, anytime, the only) search."""
        if mode is Search.ANYTIME:
            return fd.alias("lama", unit_cost=not costs)
        return list(fd.PAD_SEARCH) if constrained else fd.alias("lama-first", unit_cost=not costs)

    def first(self, folder: Path, timeout: float, *, costs: bool, mode: Search, constrained: bool) -> RawResult:
        """Translate ``folder``'s task and run the first search (one forked child when safe)."""
        options = self.options(costs=costs, mode=mode, constrained=constrained)
        anytime = mode is Search.ANYTIME
        if fd.forking_is_safe():
            return fd.Run(folder, options, timeout, anytime=anytime).finish()
        t0 = time.perf_counter()
        ended, log = fd.translate(folder, timeout)
        if ended is not None:
            return RawResult(ended, (), time.perf_counter() - t0, log)
        return fd.search(folder, options, timeout - (time.perf_counter() - t0), anytime=anytime)

    def speculate(self, domain_path: Path, problem_path: Path, timeout: float) -> fd.Run | None:
        """Start ``lama-first`` on the files as written, before PAD has read them (None when unsafe).

        ``plan`` uses the run when the task needs no compilation (then the plan is the one FD
        itself finds on these files), and cancels it otherwise; meanwhile PAD reads and checks
        the task on the other core.
        """
        if not fd.forking_is_safe() or fd.downward_dir() is None:
            return None
        folder = Path(tempfile.mkdtemp(prefix="pad-fd-"))
        try:
            run = fd.Run(folder, fd.alias("lama-first", unit_cost=True), timeout,
                         domain=str(Path(domain_path).resolve()), problem=str(Path(problem_path).resolve()))
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
        run.owns_folder = True
        return run


class Pyperplan(Engine):
    """pyperplan: pure-Python STRIPS planner, greedy best-first search with h_FF."""

    name = "pyperplan"
    features = STRIPS[:2]
    install_hint = "pip install pyperplan"

    def installed(self) -> bool:
        """Whether pyperplan is importable."""
        return importlib.util.find_spec("pyperplan") is not None

    def solve(self, domain_text: str, problem_text: str, timeout: float, *, costs: bool = False,
              mode: Search = Search.FIRST, constrained: bool = False) -> RawResult:
        """Run ``python -m pyperplan -s gbf -H hff`` and read its ``.soln`` file."""
        if not self.installed():
            raise BackendMissing(f"planner 'pyperplan' is not installed; install it with: {self.install_hint}")
        with tempfile.TemporaryDirectory(prefix="pad-pyperplan-") as tmp:
            d = Path(tmp)
            (d / "domain.pddl").write_text(domain_text, encoding="utf-8")
            (d / "problem.pddl").write_text(problem_text, encoding="utf-8")
            t0 = time.perf_counter()
            cmd = [sys.executable, "-m", "pyperplan", "-s", "gbf", "-H", "hff", "domain.pddl", "problem.pddl"]
            code, log = _run(cmd, d, timeout)
            elapsed = time.perf_counter() - t0
            if code is None:
                return RawResult(Status.TIMEOUT, (), elapsed, log)
            soln = d / "problem.pddl.soln"
            if code == 0 and soln.exists():
                return RawResult(Status.SOLVED, read_steps(soln.read_text(encoding="utf-8")), elapsed, log)
            if code == 0 and "No solution" in log or "unsolvable" in log.lower():
                return RawResult(Status.UNSOLVABLE, (), elapsed, log)
            last = [x for x in log.splitlines() if x.strip()][-2:]
            raise EngineError(f"pyperplan failed (exit {code}): {' | '.join(last)}")


class UPChild:
    """``planner.up_runner`` serving one unified-planning engine: unified-planning is imported
    once per command, in the child, which says whether the engine exists and what it takes, then
    solves each task sent to it. A request that runs out of time ends the child (the next one
    starts a new child)."""

    def __init__(self, up_name: str) -> None:
        self.up_name = up_name
        self.proc: subprocess.Popen[bytes] | None = None
        self.info: dict[str, object] = {}

    def _start(self) -> subprocess.Popen[bytes]:
        if self.proc is None or self.proc.poll() is not None:
            env = dict(os.environ)
            root = str(Path(__file__).resolve().parents[1])  # the child imports planner from this checkout
            env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
            self.proc = subprocess.Popen([sys.executable, "-m", "planner.up_runner", self.up_name],
                                         stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                         stderr=subprocess.DEVNULL, start_new_session=True, env=env)
            self.info = self._answer(None) or {"installed": False, "features": []}
        return self.proc

    def _answer(self, deadline: float | None) -> dict[str, object] | None:
        """The child's next JSON line (None when it ends or the deadline passes first)."""
        import json
        import selectors

        assert self.proc is not None and self.proc.stdout is not None
        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            if not sel.select(left):
                return None
        line = self.proc.stdout.readline()
        try:
            return json.loads(line) if line else None
        except json.JSONDecodeError:
            return None

    def engine_info(self) -> dict[str, object]:
        """``{"installed", "features"}`` as the child reports them."""
        self._start()
        return self.info

    def solve(self, domain_text: str, problem_text: str, timeout: float, *,
              constraints: bool = False) -> tuple[dict[str, object], RawResult]:
        """One task, answered within ``timeout`` + 1.5 s; the JSON answer and the RawResult it means
        (an error answer: status TIMEOUT, no steps)."""
        import json

        proc = self._start()
        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="pad-up-") as tmp:
            d = Path(tmp)
            (d / "domain.pddl").write_text(domain_text, encoding="utf-8")
            (d / "problem.pddl").write_text(problem_text, encoding="utf-8")
            request = {"domain": str(d / "domain.pddl"), "problem": str(d / "problem.pddl"), "timeout": timeout,
                       "constraints": constraints}
            obj: dict[str, object] | None = None
            if proc.stdin is not None and proc.poll() is None:
                try:
                    proc.stdin.write((json.dumps(request) + "\n").encode())
                    proc.stdin.flush()
                    obj = self._answer(time.monotonic() + timeout + 1.5)
                except BrokenPipeError:
                    obj = None
            elapsed = time.perf_counter() - t0
        if obj is None:
            alive = proc.poll() is None
            self.close()
            if alive:
                return {"status": "timeout"}, RawResult(Status.TIMEOUT, (), elapsed, "")
            raise EngineError(f"up:{self.up_name} ended without an answer (exit {proc.returncode})")
        if obj.get("status") == "error":
            return obj, RawResult(Status.TIMEOUT, (), elapsed, "")
        steps = tuple((str(n), tuple(a)) for n, a in obj.get("steps", []))  # type: ignore[attr-defined]
        return obj, RawResult(Status(str(obj["status"])), steps, elapsed, "")

    def close(self) -> None:
        """End the child: SIGTERM (it ends the planner unified-planning started), then SIGKILL."""
        proc, self.proc = self.proc, None
        if proc is None:
            return
        if proc.stdin is not None:
            try:
                proc.stdin.close()
            except BrokenPipeError:
                pass
        for sig in (signal.SIGTERM, signal.SIGKILL):
            if proc.poll() is not None:
                break
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                continue
        if proc.stdout is not None:
            proc.stdout.close()
        proc.wait()


_CHILDREN: dict[str, UPChild] = {}


def _close_children() -> None:
    for child in _CHILDREN.values():
        child.close()


def up_child(up_name: str) -> UPChild:
    """The command's one child for ``up_name`` (ended when the process exits)."""
    if not _CHILDREN:
        import atexit

        atexit.register(_close_children)
    return _CHILDREN.setdefault(up_name, UPChild(up_name))


class UPEngine(Engine):
    """Any unified-planning OneshotPlanner, fed with our PDDL text through UP's PDDLReader."""

    install_hint = "pip install unified-planning[engines]"

    def __init__(self, up_name: str) -> None:
        self.up_name = up_name
        self.name = f"up:{up_name}"
        self.installed()  # sets the features

    def installed(self) -> bool:
        """Whether unified-planning knows the engine as a one-shot planner; ``features`` from the
        ProblemKind it declares."""
        if "unified_planning" in sys.modules:  # already imported here (pad planners): no child needed
            from planner.up_runner import engine_info

            info = engine_info(self.up_name)
        else:
            info = up_child(self.up_name).engine_info()
        self.features = tuple(str(f) for f in info.get("features", ()))  # type: ignore[attr-defined]
        return bool(info.get("installed"))

    def solve(self, domain_text: str, problem_text: str, timeout: float, *, costs: bool = False,
              mode: Search = Search.FIRST, constrained: bool = False) -> RawResult:
        """Parse with UP's PDDLReader and solve with ``OneshotPlanner(name=...)`` in the child."""
        obj, raw = up_child(self.up_name).solve(domain_text, problem_text, timeout)
        if obj.get("status") == "error":
            raise EngineError(f"{self.name} failed: {obj.get('message', '')}")
        return raw


def run_up_child(up_name: str, domain_text: str, problem_text: str, timeout: float, *,
                 constraints: bool = False) -> tuple[dict[str, object], RawResult]:
    """One task through unified-planning's engine ``up_name`` in the command's child for it."""
    return up_child(up_name).solve(domain_text, problem_text, timeout, constraints=constraints)


def up_oneshot_engines() -> tuple[str, ...]:
    """Names of unified-planning engines that are OneshotPlanners (empty if UP is missing)."""
    try:
        from unified_planning.shortcuts import get_environment
    except ImportError:
        return ()
    factory = get_environment().factory
    out = []
    for name in factory.engines:
        try:
            cls = factory.engine(name)
        except Exception:  # noqa: S112 - an engine whose import fails is simply not offered
            continue
        if getattr(cls, "is_oneshot_planner", lambda: False)() and not name.startswith(("oversubscription", "replanner")):
            out.append(name)
    return tuple(out)


ENGINES: dict[str, Callable[[], Engine]] = {"fast-downward": FastDownward, "pyperplan": Pyperplan}


def engine_names() -> list[str]:
    """Registered engine names: ours first, then other unified-planning planners as ``up:NAME``."""
    return list(ENGINES) + [f"up:{n}" for n in up_oneshot_engines()]


def get_engine(name: str) -> Engine:
    """The engine called ``name``; unknown names raise InputError listing the known ones."""
    if name in ENGINES:
        return ENGINES[name]()
    if name.startswith("up:"):
        engine = UPEngine(name[3:])
        if engine.installed():
            return engine
    raise InputError(f"unknown planner '{name}'; known: {', '.join(engine_names())}")
