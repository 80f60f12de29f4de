"""tests/cli_process.py: a run that does not exit after Ctrl-C fails its test with the stacks it was stuck in, and a
run gets Ctrl-C as from a terminal even when the test process ignores or blocks SIGINT."""

import signal
from pathlib import Path

import pytest
from cli_process import CliRun

HERE = {"PYTHONPATH": str(Path(__file__).resolve().parent)}


def test_a_run_that_ignores_ctrl_c_fails_with_its_stacks():
    run = CliRun(["deaf"], module="sigint_helper", env=HERE)
    try:
        assert run.wait_until(lambda: b"ready" in run.stdout, 60.0)
        with pytest.raises(AssertionError, match=r"no exit 1 s after SIGINT \(SigBlk") as failure:
            run.interrupt(timeout_s=1.0)
        assert 'sigint_helper.py", line 13 in <module>' in str(failure.value)   # the line it sleeps on
    finally:
        run.kill()


def test_a_run_gets_ctrl_c_although_the_test_process_ignores_and_blocks_it():
    ignored = signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        run = CliRun(["waits"], module="sigint_helper", env=HERE)
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        signal.signal(signal.SIGINT, ignored)
    try:
        assert run.wait_until(lambda: b"ready" in run.stdout, 60.0)
        run.interrupt(timeout_s=30.0)
        assert run.proc.returncode == 130   # KeyboardInterrupt reached it
    finally:
        run.kill()
