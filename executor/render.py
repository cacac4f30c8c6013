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
from executor.world import World

#: Look at the workstation from the front-left, a little above (metres, degrees).
LOOKAT = (0.65, 0.0, -0.1)
DISTANCE, AZIMUTH, ELEVATION = 0.9, 200.0, -35.0


class KeyframeRenderer:
    """Renders the world to ``out_dir/NNN-label.png`` when called with a label."""

    def __init__(self, world: World, out_dir: Path, width: int = 640, height: int = 480) -> None:
        self.world = world
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        try:
            self.renderer = mujoco.Renderer(world.model, height=height, width=width)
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
        self.paths: list[Path] = []

    def __call__(self, label: str) -> Path:
        """Render the current state as one PNG; returns its path."""
        self.renderer.update_scene(self.world.data, camera=self.camera)
        rgb = np.asarray(self.renderer.render())
        path = self.out_dir / f"{len(self.paths):03d}-{label}.png"
        write_atomic(path, _png(rgb))
        self.paths.append(path)
        return path

    def close(self) -> None:
        """Free the GL context."""
        self.renderer.close()


def _png(rgb: np.ndarray) -> bytes:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    buf = io.BytesIO()
    mpimg.imsave(buf, rgb, format="png")
    return buf.getvalue()
