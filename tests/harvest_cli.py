"""Run the ``harvest`` CLI in a subprocess (a fresh process: process-wide torch settings, SIGKILL
fault injection and exit statuses are those a user gets). Shared by the CLI tests."""

import os
import subprocess
import sys

HARVEST = [sys.executable, "-m", "harvest.cli"]


def run_harvest(*args, env=None, check=True, timeout=600):
    """``harvest ARGS`` with 1 torch thread and ``CI=true`` (no progress bars), ``env`` added.
    ``check``: fail the test, showing the output, unless the exit status is 0."""
    full_env = {**os.environ, "CI": "true", "OMP_NUM_THREADS": "1", **(env or {})}
    proc = subprocess.run([*HARVEST, *map(str, args)], capture_output=True, text=True, env=full_env,
                          timeout=timeout)
    if check and proc.returncode != 0:
        raise AssertionError(f"harvest {' '.join(map(str, args))} failed ({proc.returncode}):\n"
                             f"{proc.stdout}\n{proc.stderr}")
    return proc
