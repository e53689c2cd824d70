"""Run by tests/test_zygote.py in a forked run: reports what the run sees, then exits."""

import os
import sys

import jax

if __name__ == "__main__":
    print(f"devices={len(jax.devices())} probe={os.environ.get('PROBE')} argv={sys.argv[1:]}")
    print(f"cores={sorted(os.sched_getaffinity(0))}")
    sys.exit(int(os.environ.get("PROBE_EXIT", "0")))
