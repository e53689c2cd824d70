"""`python -m launch.figure` in a clone: sfagents/launch/figure.py, run as the program."""

import runpy

if __name__ == "__main__":
    runpy.run_module("sfagents.launch.figure", run_name="__main__", alter_sys=True)
