"""Drawing of the mechanism for the env's ``render``: crank, deflected rod (with a magnification
factor), sliders B and P, a contact marker and tau.  ``rgb_array`` frames come from matplotlib's
Agg canvas; ``human`` shows them in a pygame window (``pip install pygame``)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Renderer", "rod_shape", "save_gif", "view_limits"]


def rod_shape(model, q, magnification: float = 10.0, n_points: int = 41):
    """Points (x, y) in m of the deflected rod, deflection scaled by ``magnification``."""
    r, l = model.rig.crank_length, model.rig.rod_length
    th = float(q[0])
    phi = model.phi(q)
    A = np.array([r * math.cos(th), r * math.sin(th)])
    e1 = np.array([math.cos(phi), -math.sin(phi)])
    e2 = np.array([math.sin(phi), math.cos(phi)])
    x = np.linspace(0.0, l, n_points)
    w = np.zeros_like(x)
    for i, g in enumerate(q[1:], start=1):
        w += g * np.sin(i * np.pi * x / l)
    return A[None, :] + x[:, None] * e1[None, :] + magnification * w[:, None] * e2[None, :]


#: margins of the view around the mechanism and the sliders, m
VIEW_MARGIN = 0.03
VIEW_MARGIN_RIGHT = 0.08
VIEW_HALF_HEIGHT = 0.09


def view_limits(r: float, l: float, x_B: float, x_P) -> tuple:
    """((x_min, x_max), (y_min, y_max)) of the drawn view, m: the crank's and the rod's reach
    ``[-r, l + r]`` with margins, widened to contain sliders B (at ``x_B``) and P (at ``x_P``, where
    finite) when either is past it (P, struck, slides on: on the lab task it leaves the fixed view
    by tau ~ 30); the height grows with the width, so the drawing zooms out as a whole."""
    x0 = -r - VIEW_MARGIN
    x1 = l + r + VIEW_MARGIN_RIGHT
    width = x1 - x0
    for x in (x_B, x_P):
        if x is not None and np.isfinite(x):
            x0 = min(x0, float(x) - VIEW_MARGIN)
            x1 = max(x1, float(x) + VIEW_MARGIN)
    h = VIEW_HALF_HEIGHT * (x1 - x0) / width
    return (x0, x1), (-h, h)


class Renderer:
    """Draws frames of one plant; ``mode`` is ``"rgb_array"`` or ``"human"``."""

    def __init__(self, model, mode: str = "rgb_array", size=(600, 300), magnification: float = 10.0, fps: int = 30):
        import matplotlib

        matplotlib.use("Agg", force=False)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.model = model
        self.mode = mode
        self.size = size
        self.magnification = magnification
        self.fps = fps
        dpi = 100
        self.fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        self.ax = self.fig.add_axes([0, 0, 1, 1])
        self._screen = None
        self._clock = None

    def draw(self, q, x_P: float, tau: float, contact: bool) -> np.ndarray:
        rig = self.model.rig
        r, l = rig.crank_length, rig.rod_length
        ax = self.ax
        ax.clear()
        xB = self.model.x_B(q)
        (x0, x1), (y0, y1) = view_limits(r, l, xB, x_P)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.axis("off")
        ax.axhline(0.0, color="0.8", lw=1)
        th = float(q[0])
        A = (r * math.cos(th), r * math.sin(th))
        ax.plot([0, A[0]], [0, A[1]], color="tab:blue", lw=4)
        ax.plot(0, 0, "ko", ms=6)
        pts = rod_shape(self.model, q, self.magnification)
        ax.plot(pts[:, 0], pts[:, 1], color="tab:orange", lw=2.5)
        ax.add_patch(_box(xB, 0.012, 0.016, "tab:green"))
        if x_P is not None and np.isfinite(x_P):
            ax.add_patch(_box(x_P, 0.012, 0.016, "tab:red"))
        if contact:
            ax.plot(0.5 * (xB + x_P), 0.02, marker="*", color="red", ms=14)
        ax.text(0.01, 0.95, f"tau = {tau:7.2f}   ||G||x{self.magnification:g}", transform=ax.transAxes, va="top")
        self.canvas.draw()
        frame = np.asarray(self.canvas.buffer_rgba())[..., :3].copy()
        if self.mode == "human":
            self._show(frame)
        return frame

    def _show(self, frame):
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - optional dependency
            raise ImportError("render_mode='human' needs pygame (pip install pygame)") from exc
        if self._screen is None:
            pygame.display.init()
            self._screen = pygame.display.set_mode((frame.shape[1], frame.shape[0]))
            self._clock = pygame.time.Clock()
        surf = pygame.surfarray.make_surface(np.transpose(frame, (1, 0, 2)))
        self._screen.blit(surf, (0, 0))
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.fps)

    def close(self):
        if self._screen is not None:  # pragma: no cover - needs a display
            import pygame

            pygame.display.quit()
            self._screen = None


def _box(x_center, width, height, color):
    from matplotlib.patches import Rectangle

    return Rectangle((x_center - width / 2, -height / 2), width, height, color=color)


def save_gif(frames, path, fps: float = 10.0, loop: int = 0) -> None:
    """Write ``frames`` (a sequence of H x W x 3 uint8 RGB arrays, e.g. ``env.render()`` outputs) to an
    animated GIF at ``path``, ``fps`` frames per second (Pillow).

    Raises ValueError for no frames, frames of different shapes or a non-image frame."""
    from PIL import Image

    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("save_gif: frames is empty; give at least one H x W x 3 uint8 image")
    shape = frames[0].shape
    for i, f in enumerate(frames):
        if f.ndim != 3 or f.shape[2] != 3 or f.dtype != np.uint8:
            raise ValueError(f"save_gif: frame {i} has shape {f.shape} and dtype {f.dtype}; each frame must be an "
                             "H x W x 3 uint8 RGB image")
        if f.shape != shape:
            raise ValueError(f"save_gif: frame {i} has shape {f.shape}, frame 0 {shape}; all frames must be equal")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"save_gif: fps = {fps!r}: must be a finite number > 0")
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(round(1000.0 / fps)), loop=loop,
                   optimize=True)
