"""GIF animation of a swing-up, drawn directly with PIL ``ImageDraw`` (fast: no matplotlib).

Each frame shows both links (shoulder at the centre, y up), the joints, the end effector (green while it is above
the "up" height), a dashed horizontal line at h = height_fraction (l1 + l2) (0.45 m for stage v2) and the time.
Frames are taken every 1/fps s of trajectory time, at the nearest sample; the images use a fixed 8-colour palette
so the GIF writer needs no quantisation.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from simulator.parameters import ModelParameters
from simulator.trajectory import Trajectory, read_trajectory_csv, write_atomic

# palette index -> RGB
BACKGROUND, INK, LINK1, LINK2, GUIDE, UP, DOWN = range(7)
PALETTE = [255, 255, 255, 40, 40, 40, 31, 119, 180, 214, 39, 40, 150, 150, 150, 44, 160, 44, 255, 127, 14]


def frame_indices(T: np.ndarray, fps: float) -> np.ndarray:
    """Sample index nearest to each frame time T[0] + k/fps, k = 0 ... floor((T[-1] - T[0]) fps)."""
    n_frames = int(np.floor((T[-1] - T[0]) * fps + 1e-6)) + 1
    times = T[0] + np.arange(n_frames) / fps
    idx = np.clip(np.searchsorted(T, times), 1, len(T) - 1)
    nearer_left = (times - T[idx - 1]) <= (T[idx] - times)
    return np.where(nearer_left, idx - 1, idx)


def _dashed_line(draw: ImageDraw.ImageDraw, y: float, width: int, dash: int, fill: int) -> None:
    for x in range(0, width, 2 * dash):
        draw.line([(x, y), (x + dash - 1, y)], fill=fill, width=1)


def animate_swingup(
    traj: Trajectory | str | Path,
    params: ModelParameters,
    path: str | Path,
    fps: int = 25,
    size: int = 320,
    height_fraction: float = 0.9,
    shade: np.ndarray | None = None,
    shade_label: str = "reset",
) -> Path:
    """Write a GIF of ``traj`` (a Trajectory or reference-layout CSV) to ``path`` and return the path.

    ``size`` is the square image side in pixels; the view spans ±1.15 (l1 + l2) around the shoulder.
    For 10 s at 25 fps this is 250 frames. ``shade`` (bool per sample, e.g. a v3 run's reset steps) marks the
    frames where it holds with ``shade_label`` in the corner.
    """
    traj = traj if isinstance(traj, Trajectory) else read_trajectory_csv(traj)
    T, X, _ = traj.rows()
    idx = frame_indices(T, fps)
    q = np.nan_to_num(X[idx, :2], nan=0.0, posinf=0.0, neginf=0.0)  # a diverged run is drawn hanging
    q1, q12 = q[:, 0], q[:, 0] + q[:, 1]
    reach = params.l1 + params.l2
    scale = size / (2.3 * reach)  # px per m
    c = size / 2.0
    elbow = np.stack([c + scale * params.l1 * np.sin(q1), c + scale * params.l1 * np.cos(q1)], -1)
    ee = elbow + scale * params.l2 * np.stack([np.sin(q12), np.cos(q12)], -1)  # pixel y grows downwards
    is_up = (c - ee[:, 1]) / scale > height_fraction * reach
    y_line = c - scale * height_fraction * reach

    lw = max(2, size // 64)
    rj = max(3, size // 48)
    font = ImageFont.load_default()  # once, not decoded again for every frame's text
    base = Image.new("P", (size, size), BACKGROUND)
    base.putpalette(PALETTE + [0, 0, 0] * (256 - len(PALETTE) // 3))
    draw = ImageDraw.Draw(base)
    _dashed_line(draw, y_line, size, max(4, size // 40), GUIDE)
    draw.text((size - 4, y_line + 4), f"h = {height_fraction * reach:.2f} m", fill=GUIDE, anchor="rt", font=font)
    draw.rectangle([c - 2 * rj, c - rj // 2, c + 2 * rj, c + rj // 2], fill=INK)

    frames = []
    for k in range(len(idx)):
        im = base.copy()
        d = ImageDraw.Draw(im)
        (ex, ey), (px, py) = elbow[k], ee[k]
        d.line([(c, c), (ex, ey)], fill=LINK1, width=lw)
        d.line([(ex, ey), (px, py)], fill=LINK2, width=lw)
        d.ellipse([c - rj, c - rj, c + rj, c + rj], fill=INK)
        d.ellipse([ex - rj, ey - rj, ex + rj, ey + rj], fill=INK)
        d.ellipse([px - rj, py - rj, px + rj, py + rj], fill=UP if is_up[k] else DOWN)
        d.text((6, 6), f"t = {T[idx[k]]:5.2f} s", fill=INK, font=font)
        if shade is not None and idx[k] < len(shade) and shade[idx[k]]:
            d.text((6, 20), shade_label, fill=DOWN, font=font)
        frames.append(im)
    buf = io.BytesIO()
    frames[0].save(
        buf,
        format="GIF",
        save_all=True,
        append_images=frames[1:],
        duration=round(1000 / fps),
        loop=0,
    )
    path = Path(path)
    write_atomic(path, buf.getvalue())
    return path
