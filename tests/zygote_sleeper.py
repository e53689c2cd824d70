"""Run by tests/test_zygote.py in a forked run: waits to be stopped."""

import time

if __name__ == "__main__":
    time.sleep(60)
