"""Episodes as PNG filmstrips (for eyeballing the environment and policies)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from sfagents import atomic


def filmstrip(frames: Sequence[np.ndarray], per_row: int = 10, gap: int = 2) -> np.ndarray:
    """Tiles RGB frames uint8 [H, W, 3] into rows of `per_row`, separated by white gaps."""
    if not frames:
        raise ValueError("filmstrip: frames is empty; need at least one frame")
    h, w, _ = frames[0].shape
    rows = -(-len(frames) // per_row)
    cols = min(per_row, len(frames))
    sheet = np.full((rows * (h + gap) - gap, cols * (w + gap) - gap, 3), 255, np.uint8)
    for i, frame in enumerate(frames):
        r, c = divmod(i, per_row)
        sheet[r * (h + gap) : r * (h + gap) + h, c * (w + gap) : c * (w + gap) + w] = frame
    return sheet


def save_png(path: str | os.PathLike, image: np.ndarray) -> None:
    """Writes an RGB image atomically."""
    import matplotlib.image

    with atomic.replace(path, ".png") as tmp:
        matplotlib.image.imsave(tmp, image, format="png")
