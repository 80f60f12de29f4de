"""Test helper (tests/test_cli_process.py): `python -m sigint_helper deaf` ignores SIGINT and sleeps; `... waits`
sleeps until Ctrl-C and exits 130 on it."""

import signal
import sys
import time

if __name__ == "__main__":
    if sys.argv[1] == "deaf":
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    print("ready", flush=True)
    try:
        time.sleep(600)   # the line a hung run's stacks point at
    except KeyboardInterrupt:
        sys.exit(130)
    sys.exit(0)
