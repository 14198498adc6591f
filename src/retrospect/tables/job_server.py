"""Runs commands (``python -m retrospect.<command> <args>``) in processes forked from one that has imported them.

Starting Python and importing Lightning (torch._dynamo, scipy) takes ~15 s, more than a small evaluation itself
(~4 s on the quick profile's 200 validation scenarios). A multiprocessing forkserver imports the commands once; each
job is a fresh child of it, so it is as isolated as its own ``python -m retrospect.<command>``: its own Hydra run,
logging and seeds, the caller's environment and working directory, its output in the files given. The forkserver
itself runs no torch code, so a child starts with no thread pool: ``torch.set_num_threads`` gives it the job's
threads, as ``OMP_NUM_THREADS`` does a subprocess. The tables run their jobs here; the tests their commands.
"""

from __future__ import annotations

import importlib
import importlib.util
import multiprocessing
import os
import sys
from pathlib import Path

#: What the tables' forkserver imports once: the commands of their jobs.
COMMANDS = ("retrospect.train", "retrospect.eval", "retrospect.data")


def entry_module(command: str) -> str:
    """The module whose ``main`` ``python -m <command>`` runs: a package's ``__main__``."""
    spec = importlib.util.find_spec(command)
    return f"{command}.__main__" if spec is not None and spec.submodule_search_locations else command


def run_command(command: str, args: list[str], cwd: str, env: dict, stdout: str, stderr: str, threads: int) -> None:
    """In the child: ``python -m <command> <args>`` with stdout and stderr appended to those files; its exit status
    is the child's."""
    os.chdir(cwd)
    os.environ.clear()
    os.environ.update(env, OMP_NUM_THREADS=str(threads))  # also for the processes the command starts itself
    sys.stdout.flush(), sys.stderr.flush()
    for path, stream in ((stdout, sys.stdout), (stderr, sys.stderr)):
        with open(path, "a") as f:
            os.dup2(f.fileno(), stream.fileno())
    import torch

    torch.set_num_threads(threads)
    sys.argv = [command, *args]
    importlib.import_module(entry_module(command)).main()


class JobServer:
    """``run(command, args, log_path, threads)``: the exit status of ``python -m <command> <args>`` run in a child of a
    forkserver that has imported ``commands`` (each one's entry module)."""

    def __init__(self, cwd: Path, commands: tuple[str, ...] = COMMANDS):
        self.cwd, self.commands = str(cwd), commands
        self.context = multiprocessing.get_context("forkserver")
        self.context.set_forkserver_preload([entry_module(c) for c in commands])

    def run(self, command: str, args: list[str], log_path: Path, threads: int, stderr_path: Path | None = None,
            timeout: float | None = None) -> int:  # fmt: skip
        """Output to ``log_path`` (stderr to ``stderr_path`` if given); the caller's environment at the call."""
        if command not in self.commands:
            raise ValueError(f"this job server runs {self.commands}, not {command}")
        child = self.context.Process(target=run_command, name=f"{command} {log_path.stem}",
                                     args=(command, args, self.cwd, dict(os.environ), str(log_path),
                                           str(stderr_path or log_path), threads))  # fmt: skip
        child.start()
        child.join(timeout)
        if child.is_alive():
            child.kill()
            child.join()
            raise TimeoutError(f"{command} {' '.join(args)} ran longer than {timeout} s; killed")
        return child.exitcode
