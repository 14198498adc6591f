"""Bad input gets one clear line: out-of-range options fail before any work, named errors print without a traceback."""

from __future__ import annotations

import subprocess
import traceback

import pytest
from hydra.errors import InstantiationException

from commands import command as run_command
from retrospect.cli_errors import FULL_TRACEBACK_HINT, named_error, one_line
from retrospect.config.validation import validate_config
from retrospect.errors import ConfigValueError, DataSourceError, NoScenariosError
from synthetic import SyntheticSource
from test_config import compose_train, options


def command(module: str, *args: str, full_error: bool = False) -> subprocess.CompletedProcess:
    with pytest.MonkeyPatch.context() as env:
        env.delenv("HYDRA_FULL_ERROR", raising=False)
        if full_error:
            env.setenv("HYDRA_FULL_ERROR", "1")
        return run_command(module, *args, timeout=300)


# ---- ranges, checked right after composition --------------------------------------------------------------------
@pytest.mark.parametrize(
    "override, named",
    [
        ("B=0", "B=0"), ("K=0", "K=0"), ("K=-1", "K=-1"),
        ("data.history=0", "data.history=0"), ("data.future=-3", "data.future=-3"), ("data.steps=0", "data.steps=0"),
        ("data.stride=0", "data.stride=0"), ("data.batch_size=0", "data.batch_size=0"),
        ("data.eval_batch_size=-1", "data.eval_batch_size=-1"), ("data.limit_train=0", "data.limit_train=0"),
        ("data.limit_val=-2", "data.limit_val=-2"), ("data.dt=0", "data.dt=0.0"),
        ("data.agent_dropout_select=farthest", "data.agent_dropout_select='farthest'"),
        ("trainer.max_epochs=abc", "trainer.max_epochs='abc'"), ("trainer.max_epochs=0", "trainer.max_epochs=0"),
        ("eval.agent_dropout=1.5", "eval.agent_dropout=1.5"), ("metrics.miss_criterion=ADE", "metrics.miss_criterion"),
        ("metrics.miss_threshold=0", "metrics.miss_threshold"), ("system.buffer.store=worst", "system.buffer.store"),
        ("head.dim=30", "head.dim=30 must be a multiple of head.num_heads=4"), ("head.dropout=1.0", "head.dropout"),
        ("optimizer.lr=-1", "Invalid learning rate"), ("+optimizer.lrr=0.1", "unexpected keyword argument 'lrr'"),
        ("+scheduler.step_sizee=3", "scheduler (torch.optim.lr_scheduler.StepLR) cannot be built"),
    ],
)  # fmt: skip
def test_out_of_range_options_are_named_with_their_range(override, named):
    cfg = compose_train([override])
    with pytest.raises(ConfigValueError) as info:
        validate_config(cfg)
    assert named in str(info.value)


def test_every_problem_is_listed_at_once():
    cfg = compose_train(["B=0", "data.steps=0", "data.batch_size=0"])
    with pytest.raises(ConfigValueError, match="B=0 .*integer >= 1.*data.steps=0.*data.batch_size=0"):
        validate_config(cfg)


@pytest.mark.parametrize("name", ["train", "eval", "data_cli"])
def test_shipped_configs_pass(name):
    validate_config(compose_train(["ckpt_path=/x.ckpt"] if name == "eval" else [], name=name))


@pytest.mark.parametrize("group", ["experiment", "debug", "data", "model", "head", "optimizer", "scheduler"])
def test_every_shipped_option_passes(group):
    for option in options(group):
        extra = ["K=1"] if (group, option) == ("model", "constant_velocity") else []
        validate_config(compose_train([f"{group}={option}", *extra]))


# ---- the error chain ----------------------------------------------------------------------------------------------
class BrokenSource(SyntheticSource):
    def rollouts(self, split, spec, discards, seed):
        raise DataSourceError("recording 3, row 17: NaN position; fix the file or set data.source.on_bad_track=skip")


@pytest.mark.parametrize(
    "source, history, error",
    [(BrokenSource(), 4, DataSourceError), (SyntheticSource(), 40, NoScenariosError)],  # 60 steps: no 40+2+1+30 window
)
def test_a_build_error_is_not_chained_to_the_missing_cache(source, history, error, tmp_path):
    from retrospect.data.datamodule import RolloutDataModule

    dm = RolloutDataModule(name="synthetic", dt=0.5, history=history, future=30, steps=3, source=source,
                           cache_dir=str(tmp_path))  # fmt: skip
    with pytest.raises(error) as info:
        dm.setup()
    printed = "".join(traceback.format_exception(info.value))  # what HYDRA_FULL_ERROR=1 shows
    assert printed.count("Traceback") == 1 and "manifest" not in printed


def test_the_named_error_is_found_inside_hydras_wrapper():
    try:
        try:
            raise DataSourceError("root /x is not a folder; set data.source.root")
        except DataSourceError as e:
            raise InstantiationException("Error in call to target 'Source'") from e
    except InstantiationException as wrapped:
        assert isinstance(named_error(wrapped), DataSourceError)
        assert one_line(wrapped) == "DataSourceError: root /x is not a folder; set data.source.root"
    assert one_line(ValueError("a bug")) is None


# ---- the commands ---------------------------------------------------------------------------------------------------
def assert_one_line(proc: subprocess.CompletedProcess, error: str, *words: str) -> None:
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = [line for line in proc.stderr.splitlines() if line.startswith(f"{error}: ")]
    assert len(lines) == 1, proc.stderr[-3000:]
    assert all(w in lines[0] for w in words), lines[0]
    assert FULL_TRACEBACK_HINT in proc.stderr


def test_train_refuses_b0_before_any_work(tmp_path):
    proc = command("retrospect.train", "B=0", f"hydra.run.dir={tmp_path}")
    assert_one_line(proc, "ConfigValueError", "B=0", "integer >= 1")
    assert not (tmp_path / "metrics.json").exists() and not (tmp_path / "checkpoints").exists()


def test_eval_names_a_missing_checkpoint(tmp_path):
    proc = command("retrospect.eval", f"ckpt_path={tmp_path / 'none.ckpt'}", f"hydra.run.dir={tmp_path}")
    assert_one_line(proc, "CheckpointError", "none.ckpt does not exist", "ckpt_path=")


def test_data_command_names_a_source_error_wrapped_by_instantiate(tmp_path):
    absent = tmp_path / "absent"
    proc = command("retrospect.data", "data=interaction", f"data.source.root={absent}", f"hydra.run.dir={tmp_path}")
    assert_one_line(proc, "DataSourceError", str(absent), "data.source.root")


def test_tables_command_names_a_bad_stage(tmp_path):
    proc = command("retrospect.tables", "stage=everything", f"hydra.run.dir={tmp_path}")
    assert_one_line(proc, "PlanError", "stage must be run, collect, all or status, got 'everything'")


def test_full_traceback_on_request(tmp_path):
    proc = command("retrospect.train", "B=0", f"hydra.run.dir={tmp_path}", full_error=True)
    assert proc.returncode == 1
    assert "Traceback" in proc.stderr and "ConfigValueError: B=0" in proc.stderr
