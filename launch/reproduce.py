"""`python -m launch.reproduce` in a clone: sfagents/launch/reproduce.py, run as the program."""

import runpy

if __name__ == "__main__":
    runpy.run_module("sfagents.launch.reproduce", run_name="__main__", alter_sys=True)
