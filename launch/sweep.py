"""`python -m launch.sweep` in a clone: sfagents/launch/sweep.py, run as the program."""

import runpy

if __name__ == "__main__":
    from sfagents.launch import stop_at_start

    stop_at_start()  # a signal during the imports: one line, not a traceback
    runpy.run_module("sfagents.launch.sweep", run_name="__main__", alter_sys=True)
