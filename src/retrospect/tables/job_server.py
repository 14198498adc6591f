"""Runs the tables' jobs in processes forked from one that has imported ``retrospect.train`` and ``retrospect.eval``.

Starting Python and importing Lightning (torch._dynamo, scipy) takes ~15 s, more than a small evaluation itself
(~4 s on the quick profile's 200 validation scenarios). A multiprocessing forkserver imports the commands once; each
job is a fresh child of it, so it is as isolated as its own ``python -m retrospect.<command>``: its own Hydra run,
logging and seeds, its output appended to the job's log. The forkserver itself runs no torch code, so a child starts
with no thread pool: ``torch.set_num_threads`` gives it the job's threads, as ``OMP_NUM_THREADS`` does a subprocess.
"""

from __future__ import annotations

import importlib
import multiprocessing
import os
import sys
from pathlib import Path

#: What the forkserver imports once: every command the tables run.
COMMANDS = ("retrospect.train", "retrospect.eval")


def run_command(module: str, args: list[str], log_path: str, threads: int, cwd: str) -> None:
    """In the child: ``python -m <module> <args>`` with stdout and stderr appended to ``log_path``; its exit status
    is the child's."""
    os.chdir(cwd)
    with open(log_path, "a") as log:
        sys.stdout.flush(), sys.stderr.flush()
        os.dup2(log.fileno(), sys.stdout.fileno())
        os.dup2(log.fileno(), sys.stderr.fileno())
    os.environ["OMP_NUM_THREADS"] = str(threads)  # for the processes the job starts itself
    import torch

    torch.set_num_threads(threads)
    sys.argv = [module, *args]
    importlib.import_module(module).main()


class JobServer:
    """``run(module, args, log_path, threads)``: the exit status of the command run in a child of the forkserver."""

    def __init__(self, cwd: Path):
        self.cwd = str(cwd)
        self.context = multiprocessing.get_context("forkserver")
        self.context.set_forkserver_preload(list(COMMANDS))

    def run(self, module: str, args: list[str], log_path: Path, threads: int) -> int:
        if module not in COMMANDS:
            raise ValueError(f"the job server runs {COMMANDS}, not {module}")
        child = self.context.Process(target=run_command, args=(module, args, str(log_path), threads, self.cwd),
                                     name=f"{module} {log_path.stem}")  # fmt: skip
        child.start()
        child.join()
        return child.exitcode
