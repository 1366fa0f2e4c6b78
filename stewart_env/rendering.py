"""Pictures of the manipulator: base, legs (coloured by force) and platform, and GIF animations."""

from __future__ import annotations

from typing import Any

import numpy as np

from .kinematics import rotation
from .model import StewartModel

__all__ = ["StewartRenderer", "save_animation"]


class StewartRenderer:
    """Draws the machine at a pose into a uint8 (H, W, 3) array with matplotlib (Agg)."""

    def __init__(self, model: StewartModel, width: int = 480, height: int = 480, force_scale: float | None = None):
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.model = model
        self.width, self.height = int(width), int(height)
        self.fig = Figure(figsize=(self.width / 100, self.height / 100), dpi=100)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_subplot(111, projection="3d")
        self.force_scale = force_scale if force_scale is not None else 4.0 * float(np.abs(model.static_forces()).max())
        self._window = None

    def frame(self, q: Any, F: Any = None, title: str = "") -> np.ndarray:
        """The picture at pose ``q`` with leg forces ``F`` (N; colour blue = pull, red = push)."""
        import matplotlib.pyplot as plt

        q = np.asarray(q, float)
        ax = self.ax
        ax.cla()
        B = self.model.base_joints
        R = rotation(q[3], q[4], q[5])
        Pw = q[:3] + self.model.platform_joints @ R.T
        cmap = plt.get_cmap("coolwarm")
        F = np.zeros(6) if F is None else np.asarray(F, float)
        for poly, color in ((B, "0.35"), (Pw, "tab:blue")):
            ang = np.arctan2(poly[:, 1] - poly[:, 1].mean(), poly[:, 0] - poly[:, 0].mean())
            o = np.argsort(ang)
            loop = np.vstack([poly[o], poly[o][:1]])
            ax.plot(loop[:, 0], loop[:, 1], loop[:, 2], color=color, lw=2)
        for i in range(6):
            c = cmap(0.5 + 0.5 * np.clip(F[i] / self.force_scale, -1, 1))
            ax.plot([B[i, 0], Pw[i, 0]], [B[i, 1], Pw[i, 1]], [B[i, 2], Pw[i, 2]], color=c, lw=4)
        ax.scatter(*q[:3], color="k", s=10)
        ax.set_xlim(-1.3, 1.3)
        ax.set_ylim(-1.3, 1.3)
        ax.set_zlim(0.0, 1.8)
        ax.set_box_aspect((2.6, 2.6, 1.8))
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        if title:
            ax.set_title(title, fontsize=9)
        self.canvas.draw()
        img = np.asarray(self.canvas.buffer_rgba())[..., :3]
        return np.ascontiguousarray(img, dtype=np.uint8)

    def show(self, img: np.ndarray) -> None:
        """Show a frame in a window (a no-op where matplotlib has no interactive backend)."""
        import matplotlib.pyplot as plt

        if plt.get_backend().lower() == "agg":
            return
        if self._window is None:
            plt.ion()
            fig = plt.figure("stewart-gym")
            self._window = (fig, fig.add_subplot(111).imshow(img))
            fig.axes[0].axis("off")
        else:
            self._window[1].set_data(img)
        self._window[0].canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None


def save_animation(model: StewartModel, trajectory, path: str, *, fps: int = 20, max_frames: int = 100, width: int = 400, height: int = 400) -> str:
    """Write a GIF of a recorded :class:`~stewart_env.simulator.Trajectory` and return the path."""
    from PIL import Image

    if trajectory.t.size == 0:
        raise ValueError("the trajectory has no samples (simulate with record=True)")
    idx = np.unique(np.linspace(0, trajectory.t.size - 1, min(max_frames, trajectory.t.size)).round().astype(int))
    r = StewartRenderer(model, width, height)
    frames = [Image.fromarray(r.frame(trajectory.q[k], trajectory.F[k], f"t = {trajectory.t[k]:.3f} s")) for k in idx]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return path
