"""The tables run their jobs in children of a forkserver that has imported the commands (tables/job_server.py): a job
run there gives bit for bit the numbers of the same command as its own subprocess, with the job's threads (a CPU
training's numbers depend on them), and a failing job its exit status and its error in the job's log."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from retrospect.config.schema import project_root
from retrospect.tables.job_server import JobServer
from retrospect.tables.plan import Job
from retrospect.tables.runner import run_job
from test_resume import TINY_SUMO

DATA = [*TINY_SUMO, "data.limit_val=16", "seed=0"]
TRAIN = ["experiment=quick", "model=gru", "head=ret_c", "B=2", "data.limit_train=24", "trainer.max_epochs=1", "logger=csv"]


@pytest.fixture(scope="module")
def server() -> JobServer:
    return JobServer(Path(project_root()))


def numbers(run_dir: Path) -> dict:
    record = json.loads((run_dir / "metrics.json").read_text())
    return {k: record[k] for k in ("minADE", "minFDE", "MR")}


@pytest.mark.slow
def test_a_job_in_the_server_gives_the_numbers_of_its_own_subprocess(server, tmp_path):
    data = [*DATA, f"paths.cache_dir={tmp_path / 'cache'}"]
    runs = {}
    for way, via in (("subprocess", None), ("server", server)):
        trained = run_job(Job("train", way, "train", [*TRAIN, *data], threads=2), tmp_path, via)
        ckpt = json.loads((trained / "metrics.json").read_text())["checkpoint"]
        evaluated = run_job(Job("eval", way, "eval", [f"ckpt_path='{ckpt}'", "eval.agent_dropout=0.5", *data]), tmp_path, via)
        runs[way] = numbers(trained), numbers(evaluated)
        assert (evaluated / ".hydra" / "overrides.yaml").is_file()  # Hydra's own run directory, as published
        assert "minADE per step" in (tmp_path / way / "eval.log").read_text()  # the child's output in the job's log
    assert runs["server"] == runs["subprocess"]


def test_a_failing_job_in_the_server_raises_with_its_log(server, tmp_path):
    job = Job("eval", "sweep", "broken", [f"ckpt_path={tmp_path / 'none.ckpt'}"])
    with pytest.raises(RuntimeError, match=r"eval sweep/broken failed \(exit 1\); see .*broken\.log"):
        run_job(job, tmp_path, server)
    assert "CheckpointError: checkpoint" in (tmp_path / "sweep" / "broken.log").read_text()
