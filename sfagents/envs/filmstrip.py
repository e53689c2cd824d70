"""Episodes as PNG filmstrips (for eyeballing the environment and policies)."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Sequence

import numpy as np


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
    """Writes an RGB image atomically: a temporary file in the same folder, then a rename."""
    import matplotlib.image

    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".png", dir=folder)
    os.chmod(tmp, 0o644)  # mkstemp makes it private; results are for sharing
    os.close(fd)
    try:
        matplotlib.image.imsave(tmp, image, format="png")
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
