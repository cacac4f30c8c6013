"""PNG key frames of an execution, rendered off screen (EGL, or OSMesa where EGL is missing).

MuJoCo picks its OpenGL backend when it is first imported, from MUJOCO_GL: the command line sets
it (pad/commands/execution.py) before anything imports mujoco.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from domains.errors import EngineError
from domains.files import write_atomic
from executor.sim.world import World

#: Look at the workstation from the front-left, a little above (metres, degrees).
LOOKAT = (0.65, 0.0, -0.1)
DISTANCE, AZIMUTH, ELEVATION = 0.9, 200.0, -35.0


class StateRenderer:
    """Renders states (MjData) of one model as PNG bytes, from the key frames' camera.

    Needs no World: a worker process that received the model and a state can draw the frame
    the executor's process would have drawn, pixel for pixel.
    """

    def __init__(self, model: mujoco.MjModel, width: int = 640, height: int = 480) -> None:
        try:
            self.renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as err:  # no usable OpenGL context
            raise EngineError(
                f"off-screen rendering is unavailable ({err}); install EGL or OSMesa"
            ) from err
        self.camera = mujoco.MjvCamera()
        self.camera.lookat[:] = LOOKAT
        self.camera.distance, self.camera.azimuth, self.camera.elevation = (
            DISTANCE,
            AZIMUTH,
            ELEVATION,
        )

    def png(self, data: mujoco.MjData) -> bytes:
        """The state ``data`` (of this renderer's model) as one PNG image."""
        self.renderer.update_scene(data, camera=self.camera)
        return _png(np.asarray(self.renderer.render()))

    def close(self) -> None:
        """Free the GL context."""
        self.renderer.close()


class KeyframeRenderer:
    """Renders the world to ``out_dir/NNN-label.png`` when called with a label."""

    def __init__(self, world: World, out_dir: Path, width: int = 640, height: int = 480) -> None:
        self.world = world
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.state_renderer = StateRenderer(world.model, width, height)
        self.renderer = self.state_renderer.renderer
        self.camera = self.state_renderer.camera
        self.paths: list[Path] = []

    def __call__(self, label: str) -> Path:
        """Render the current state as one PNG; returns its path."""
        path = self.out_dir / f"{len(self.paths):03d}-{label}.png"
        write_atomic(path, self.state_renderer.png(self.world.data))
        self.paths.append(path)
        return path

    def close(self) -> None:
        """Free the GL context."""
        self.state_renderer.close()


def _png(rgb: np.ndarray) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    buf = io.BytesIO()
    mpimg.imsave(buf, rgb, format="png")
    return buf.getvalue()
