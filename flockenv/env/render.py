"""Rendering of a flock: a small numpy rasteriser, a human viewer and a GIF writer.

:func:`render_frame` draws an oblique orthographic view of the periodic box
(azimuth 30 degrees, elevation 20 degrees), birds as disks painted far to near,
coloured by their speed fluctuation ``dv_i = |v_i| - s`` on a blue (slower than
the flock) - grey - red (faster) scale saturating at ``3 std(dv)``. It needs
only numpy, so it runs headless and in worker processes.

``render_mode="human"`` shows the frames in a matplotlib window when an
interactive backend is available; without a display (backend ``Agg``) it is a
documented no-op, so ``render_mode="human"`` is safe in tests and on servers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

#: Endpoints of the diverging colour scale (matplotlib's ``coolwarm``).
_COLD = np.array([59.0, 76.0, 192.0])
_MID = np.array([221.0, 221.0, 221.0])
_HOT = np.array([180.0, 4.0, 38.0])
_BACKGROUND = 255
_EDGE = np.array([120, 120, 120], dtype=np.uint8)


def _rotation(azim_deg: float = 30.0, elev_deg: float = 20.0) -> np.ndarray:
    a, e = math.radians(azim_deg), math.radians(elev_deg)
    rz = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0], [0, 0, 1]])
    rx = np.array([[1.0, 0, 0], [0, math.cos(e), -math.sin(e)], [0, math.sin(e), math.cos(e)]])
    return rx @ rz


_R = _rotation()


def colours(dv: np.ndarray) -> np.ndarray:
    """``(N, 3)`` uint8 colours of speed fluctuations ``dv`` (blue slow, red fast)."""
    scale = 3.0 * float(np.std(dv))
    t = np.clip(dv / scale, -1.0, 1.0) if scale > 0 else np.zeros_like(dv)
    t = t[:, None]
    rgb = np.where(t < 0, _MID + (-t) * (_COLD - _MID), _MID + t * (_HOT - _MID))
    return rgb.astype(np.uint8)


def render_frame(pos: np.ndarray, vel: np.ndarray, box: np.ndarray, size: int = 320) -> np.ndarray:
    """Draw one snapshot.

    Args:
        pos: ``(N, 3)`` positions in ``[0, L_a)``.
        vel: ``(N, 3)`` velocities.
        box: ``(3,)`` box sides.
        size: image side in pixels.

    Returns:
        ``(size, size, 3)`` uint8 RGB image.
    """
    box = np.asarray(box, dtype=np.float64)
    centre = 0.5 * box
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float) * box
    proj_c = (corners - centre) @ _R.T
    half = float(np.max(np.abs(proj_c[:, [0, 2]]))) * 1.05
    scale = 0.5 * size / half

    def to_px(p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = (p - centre) @ _R.T
        x = (q[:, 0] * scale + 0.5 * size).astype(np.int64)
        y = (0.5 * size - q[:, 2] * scale).astype(np.int64)
        return x, y, q[:, 1]

    img = np.full((size, size, 3), _BACKGROUND, dtype=np.uint8)
    # Box edges: pairs of corners differing in one coordinate.
    for a in range(8):
        for b in range(a + 1, 8):
            if bin(a ^ b).count("1") == 1:
                seg = corners[a] + np.linspace(0, 1, 2 * size)[:, None] * (corners[b] - corners[a])
                x, y, _ = to_px(seg)
                ok = (x >= 0) & (x < size) & (y >= 0) & (y < size)
                img[y[ok], x[ok]] = _EDGE
    x, y, depth = to_px(np.asarray(pos, dtype=np.float64))
    v = np.asarray(vel, dtype=np.float64)
    speed = np.sqrt(np.einsum("ij,ij->i", v, v))
    rgb = colours(speed - speed.mean())
    # Far birds first, near birds painted over them; nearer birds slightly darker
    # edges are skipped for speed, depth ordering alone reads as 3D.
    order = np.argsort(depth)[::-1]
    x, y, rgb = x[order], y[order], rgb[order]
    radius = max(1, int(round(0.18 * scale)))
    offs = [
        (dx, dy)
        for dx in range(-radius, radius + 1)
        for dy in range(-radius, radius + 1)
        if dx * dx + dy * dy <= radius * radius
    ]
    for dx, dy in offs:
        xx, yy = x + dx, y + dy
        ok = (xx >= 0) & (xx < size) & (yy >= 0) & (yy < size)
        img[yy[ok], xx[ok]] = rgb[ok]
    return img


class HumanViewer:
    """Shows frames in a matplotlib window when one can be opened; otherwise does nothing."""

    def __init__(self) -> None:
        self._fig = None
        self._im = None
        self.available = _interactive_backend()

    def show(self, frame: np.ndarray, title: str = "") -> None:
        """Display ``frame`` without blocking (no-op without a display)."""
        if not self.available:
            return
        import matplotlib.pyplot as plt

        if self._fig is None:
            plt.ion()
            self._fig, ax = plt.subplots(figsize=(5, 5))
            ax.set_axis_off()
            self._im = ax.imshow(frame)
            self._ax = ax
        else:
            self._im.set_data(frame)
        self._ax.set_title(title, fontsize=9)
        self._fig.canvas.draw_idle()
        plt.pause(0.001)

    def close(self) -> None:
        """Close the window if one was opened."""
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None


def _interactive_backend() -> bool:
    try:
        import matplotlib
    except ImportError:  # pragma: no cover - matplotlib is a dependency
        return False
    backend = matplotlib.get_backend().lower()
    return (
        backend not in ("agg", "pdf", "ps", "svg", "cairo", "template") and "inline" not in backend
    )


def write_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float = 15.0) -> Path:
    """Write RGB frames to an animated GIF (imageio if installed, else Pillow).

    Args:
        frames: ``(H, W, 3)`` uint8 images.
        path: output file (``.gif``).
        fps: frames per second.

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not frames:
        raise ValueError("write_gif: no frames")
    try:
        import imageio.v3 as iio

        iio.imwrite(path, np.stack(frames), duration=1000.0 / fps, loop=0)
    except ImportError:
        from PIL import Image

        imgs = [Image.fromarray(f) for f in frames]
        imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)
    return path


def record_episode(
    env,
    policy: Callable[[np.ndarray], np.ndarray],
    path: str | Path,
    *,
    steps: int | None = None,
    every: int = 1,
    seed: int | None = None,
    fps: float = 15.0,
) -> Path:
    """Run ``policy`` on a :class:`~flockenv.env.flock.FlockParallelEnv` and save a GIF.

    Args:
        env: the parallel env (any ``render_mode``; frames come from
            :meth:`~flockenv.env.flock.FlockParallelEnv.frame`).
        policy: ``(N, k) obs -> (N,)`` or ``(N, 1)`` actions (e.g. a baseline).
        path: output ``.gif``.
        steps: env steps (default: until the episode ends).
        every: keep one frame every ``every`` steps.
        seed: reset seed.
        fps: frames per second.

    Returns:
        The path written.
    """
    obs, _ = env.reset_array(seed=seed)
    frames = [env.frame()]
    n = 0
    while steps is None or n < steps:
        obs, _, term, trunc, _ = env.step_array(policy(obs))
        n += 1
        if n % every == 0:
            frames.append(env.frame())
        if term or trunc:
            break
    return write_gif(frames, path, fps)
