"""`python -m launch.main` in a clone: sfagents/launch/main.py, run as the program."""

import runpy

if __name__ == "__main__":
    runpy.run_module("sfagents.launch.main", run_name="__main__", alter_sys=True)
