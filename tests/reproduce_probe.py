"""Started by tests/test_reproduce.py through the scheduler's `start`: says what it sees."""

import os
import sys

if __name__ == "__main__":
    cores = sorted(os.sched_getaffinity(0))
    print(f"cores={cores} probe={os.environ.get('PROBE')} argv={sys.argv[1:]} cwd={os.getcwd()}")
    print(f"stdin={sys.stdin.read()!r}", file=sys.stderr)
    sys.exit(3)
