"""What a launcher's process does not print: the aftermath of a failed orbax checkpoint
read or write, whose failure the job itself reports in one line (docs/running.md, Faults).

Orbax and TensorStore leave, beside the error they raise: errors their writer threads log
(absl), asyncio's "Task/Future exception was never retrieved" for their own tasks, "Event
loop is closed" from TensorStore's threads calling back into a loop orbax has closed, and
coroutines of orbax that never ran to the end. `install` drops exactly those, for the
launchers only: importing sfagents changes no hook and no logger.
"""

from __future__ import annotations

import logging
import os
import sys
import traceback

# What orbax's and TensorStore's own errors carry: a file of orbax, TensorStore's kvstore
MARKS = (f"{os.sep}orbax{os.sep}", "OCDBT", "TensorStore", "tensorstore")


def aftermath(error: BaseException | None, obj=None) -> bool:
    """Whether an error reported outside the job (a hook's) is orbax's aftermath."""
    if isinstance(error, RuntimeError) and str(error) == "Event loop is closed":
        return True
    code = getattr(obj, "cr_code", None)
    return code is not None and MARKS[0] in code.co_filename


class _Filter(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.ERROR:
            return True
        error = record.exc_info[1] if record.exc_info else None
        tb = record.exc_info[2] if record.exc_info else None
        frames = [f.filename for f in traceback.extract_tb(tb)] if tb is not None else []
        texts = (record.pathname, record.getMessage(), str(error or ""), *frames)
        return not any(mark in x for x in texts for mark in MARKS)


def install() -> None:
    """The hooks and log filters of the module docstring, in this process."""
    excepthook, unraisablehook = sys.excepthook, sys.unraisablehook

    def quiet_excepthook(kind, error, tb):
        if not aftermath(error):
            excepthook(kind, error, tb)

    def quiet_unraisablehook(unraisable):
        if not aftermath(unraisable.exc_value, unraisable.object):
            unraisablehook(unraisable)

    sys.excepthook, sys.unraisablehook = quiet_excepthook, quiet_unraisablehook
    for name in ("absl", "asyncio"):
        logging.getLogger(name).addFilter(_Filter())
