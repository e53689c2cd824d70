"""The launchers: sfagents-train, -gpi-eval, -sweep, -figure, -reproduce and -demo."""

import os
import signal
import sys


def stop_at_start() -> None:
    """Until a launcher's main takes over (`main.stops_on_signals`): SIGINT or SIGTERM ends
    the process at once with one line and exit status 128 + N, since nothing has been
    written yet. A signal the parent ignores (nohup, a shell's background job) stays
    ignored."""

    def stop(signum, _frame):
        sys.stderr.write(f"stopped by signal {signum}; rerun the same command to resume\n")
        sys.stderr.flush()
        os._exit(128 + signum)

    for sig in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, stop)
