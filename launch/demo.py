"""`python -m launch.demo` in a clone: sfagents/launch/demo.py, run as the program."""

import runpy

if __name__ == "__main__":
    runpy.run_module("sfagents.launch.demo", run_name="__main__", alter_sys=True)
