"""Work done beside the demo's simulation, in one worker process: key frames and GMR figures.

The simulation keeps the demo's process busy; pickling the MuJoCo state at a key frame and
drawing it in a second process lets the robot move on meanwhile.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from domains.errors import PadError
from domains.files import write_atomic

__all__ = ["KeyFrames", "aside_worker", "draw_gmr", "drawn"]


def aside_worker() -> Any:
    """One worker process beside the simulation, or None where processes cannot be started."""
    from pad.runner import worker_pool

    try:
        return worker_pool(1)
    except OSError:
        return None


def draw_gmr(prims: dict[str, Any], folder: str) -> dict[str, list[Path]]:
    """Worker: the GMR figures (Figs. 22-23) of every primitive, as pad.report.write_figures names them."""
    from learning.plots import plot_primitive

    return {action: plot_primitive(prim, folder, stem=f"gmr-{action}") for action, prim in sorted(prims.items())}


def drawn(future: Any) -> dict[str, list[Path]] | None:
    """The GMR figures drawn aside; None if that failed (the figures stage then draws them)."""
    try:
        return None if future is None else future.result()
    except Exception:  # noqa: BLE001 - any worker failure: drawn again in this process
        return None


class KeyFrames:
    """Executor key-frame callback around executor.sim.render; a missing GL is noted, not fatal.

    With a worker pool the frames are drawn there (the state is pickled when the executor calls,
    so the simulation goes on meanwhile); ``close`` waits for them. Without one, in this process.
    """

    def __init__(self, executor: Any, folder: Path, *, small: bool, pool: Any = None) -> None:
        self.executor = executor
        self.folder = folder
        self.size = (320, 240) if small else (640, 480)
        self.paths: list[Path] = []
        self.error = ""
        self._renderer: Any = None
        self._pool = pool
        self._pending: list[tuple[Path, Any]] = []

    def __call__(self, label: str) -> None:
        if self.error:
            return
        if self._pool is not None:
            self._submit(label)
            return
        try:
            if self._renderer is None:
                from executor.sim.render import KeyframeRenderer

                self._renderer = KeyframeRenderer(self.executor.world, self.folder, *self.size)
            self.paths.append(self._renderer(label))
        except (PadError, OSError, RuntimeError) as err:  # no EGL/OSMesa here: the run goes on without frames
            self.error = f"{type(err).__name__}: {err}"

    def _submit(self, label: str) -> None:
        import pickle

        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / f"{len(self._pending):03d}-{label}.png"  # numbered as KeyframeRenderer does
        state = pickle.dumps(self.executor.world.data)  # now: the simulation moves on
        try:
            fut = self._pool.submit(_render_state, state, str(path), *self.size)
        except RuntimeError as err:  # the worker is gone
            self.error = f"{type(err).__name__}: {err}"
            return
        self._pending.append((path, fut))

    def _collect(self) -> None:
        """Wait for the frames drawn aside; from the first that failed on, none is kept (as in process)."""
        for path, fut in self._pending:
            if not self.error:
                try:
                    fut.result()
                    self.paths.append(path)
                    continue
                except (PadError, OSError, RuntimeError) as err:
                    self.error = f"{type(err).__name__}: {err}"
            if not fut.cancel():  # already being drawn or drawn: wait for it, then drop its file
                fut.exception()
                path.unlink(missing_ok=True)
        self._pending = []

    def shown(self) -> list[Path]:
        """The frames the report shows: the start, the last attempt of each plan step, the end."""
        last: dict[str, Path] = {}
        for p in self.paths:
            key = p.stem.split("-", 1)[1].split("-", 1)[0]  # NNN-step3-hammering-2 -> step3
            last[key] = p
        return list(last.values())

    def close(self) -> None:
        """Wait for the frames drawn aside; free the GL context."""
        self._collect()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


#: Worker state: (width, height) -> executor.sim.render.StateRenderer of the model being executed.
_STATE_RENDERERS: dict[tuple[int, int], Any] = {}


def _render_state(state: bytes, path: str, width: int, height: int) -> None:
    """Worker: a pickled MjData (it carries its model) as a PNG key frame at ``path``."""
    import pickle

    from executor.sim.render import StateRenderer

    data = pickle.loads(state)
    key = (width, height)
    if key not in _STATE_RENDERERS:  # one per worker process: the stage has one worker, one model
        _STATE_RENDERERS[key] = StateRenderer(data.model, width, height)
    write_atomic(Path(path), _STATE_RENDERERS[key].png(data))
