"""Atomic file writes: a temporary file in the destination's folder, then a rename.

A reader (or a crash) never sees a half-written result: the path holds the
old content or the new, never a part. Files are made readable by others
(tempfile makes them private).
"""

from __future__ import annotations

import contextlib
import os
import tempfile


@contextlib.contextmanager
def replace(path: str | os.PathLike, suffix: str = ".tmp"):
    """Yields a temporary path to write; on success it replaces `path`, on error it is removed."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=suffix, dir=folder)
    os.close(fd)
    os.chmod(tmp, 0o644)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
