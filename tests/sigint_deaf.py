"""Test helper: a process that ignores SIGINT and sleeps (tests/test_cli_process.py: a hung run's stacks)."""

import signal
import sys
import time

if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    print("ready", flush=True)
    time.sleep(600)
    sys.exit(0)
