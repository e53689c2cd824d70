"""Many launcher command lines that stop early (refusals), each in a process of its own, for
the cost of one Python start-up.

  python tests/forked_launches.py CASES.json

CASES.json is a list of {"module", "args", "cwd", "stdout", "stderr", "rc"}. This process
imports what the launchers import, without starting JAX's backend or importing a launcher,
then forks one child per case. A child runs `python -m module args` as the interpreter
would (`runpy`, as `__main__`, with its own flags, working directory and output files) and
its exit status goes to the case's "rc" file. The children run the launchers' code from
the command line on; the Python start-up is what they share, and the tests that use this
also run some cases as plain subprocesses (tests/test_launch.py).
"""

from __future__ import annotations

import json
import os
import runpy
import sys
import traceback


def _child(case: dict) -> int:
    os.chdir(case["cwd"])
    for fd, name in ((1, case["stdout"]), (2, case["stderr"])):
        os.dup2(os.open(name, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644), fd)
    sys.argv = [case["module"], *case["args"]]
    try:
        runpy.run_module(case["module"], run_name="__main__", alter_sys=True)
        return 0
    except SystemExit as stop:
        if stop.code is None or isinstance(stop.code, int):
            return stop.code or 0
        print(stop.code, file=sys.stderr)
        return 1
    except BaseException:  # noqa: BLE001 - reported like the interpreter would
        traceback.print_exc()
        return 1
    finally:
        sys.stdout.flush()
        sys.stderr.flush()


def main(path: str) -> None:
    with open(path) as f:
        cases = json.load(f)
    # What every launcher imports once it has parsed its flags; JAX's backend stays unstarted.
    import jax  # noqa: F401
    import ml_collections  # noqa: F401
    from absl import app, flags, logging  # noqa: F401

    import sfagents.agents  # noqa: F401
    import sfagents.config  # noqa: F401
    import sfagents.envs  # noqa: F401
    import sfagents.train  # noqa: F401

    children = {}
    for case in cases:
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            os._exit(_child(case))
        children[pid] = case
    for pid, case in children.items():
        _, status = os.waitpid(pid, 0)
        with open(case["rc"], "w") as f:
            f.write(str(os.waitstatus_to_exitcode(status)))


if __name__ == "__main__":
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    main(sys.argv[1])
