"""tests/cli_process.py: a run that does not exit after Ctrl-C fails its test with the stacks it was stuck in."""

from pathlib import Path

import pytest
from cli_process import CliRun


def test_a_run_that_ignores_ctrl_c_fails_with_its_stacks():
    run = CliRun([], module="sigint_deaf", env={"PYTHONPATH": str(Path(__file__).resolve().parent)})
    try:
        assert run.wait_until(lambda: b"ready" in run.stdout, 60.0)
        with pytest.raises(AssertionError, match=r"no exit 1 s after SIGINT") as failure:
            run.interrupt(timeout_s=1.0)
        assert 'sigint_deaf.py", line 10 in <module>' in str(failure.value)   # the line it sleeps on
    finally:
        run.kill()
