"""``command(module, *args)``: a project command as its user runs it (``python -m <module> <args>``), in a child of a
forkserver that has imported the commands once per test process (tables/job_server.py; equal to a subprocess bit
for bit, ``test_job_server.py``), so a test pays no Python and Lightning start-up (~15 s) per command."""

from __future__ import annotations

import functools
import subprocess
import sys
import tempfile
from pathlib import Path

from retrospect.tables.job_server import JobServer

ROOT = Path(__file__).resolve().parents[1]
COMMANDS = ("retrospect.train", "retrospect.eval", "retrospect.data", "retrospect.tables")  # those the tests run here


@functools.cache
def server() -> JobServer:
    return JobServer(ROOT, COMMANDS)


def command(module: str, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """Its exit status, stdout and stderr, as ``subprocess.run(..., capture_output=True, text=True)`` gives them; the
    environment is the test's at the call (one torch thread, as conftest sets)."""
    with tempfile.TemporaryDirectory() as tmp:
        out, err = Path(tmp, "stdout"), Path(tmp, "stderr")
        code = server().run(module, list(args), out, threads=1, stderr_path=err, timeout=timeout)
        return subprocess.CompletedProcess([module, *args], code, out.read_text(), err.read_text())


def succeeded(module: str, *args: str) -> subprocess.CompletedProcess:
    """``command``, asserted to exit with 0 (the end of its output in the message otherwise)."""
    proc = command(module, *args)
    assert proc.returncode == 0, f"{module} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    return proc


def succeeded_in_subprocess(module: str, *args: str) -> subprocess.CompletedProcess:
    """``python -m <module> <args>`` as its own process, asserted to exit with 0: for commands that start copies of
    themselves from their command line (DDP's script launcher, Hydra's process launchers)."""
    proc = subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"{module} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    return proc
