"""A new head is one module and one config: a throwaway head, written into tmp and found as a module of
``retrospect.heads``, composes, trains and evaluates through the commands' Hydra path, and the tables label it from
its ``CONFIG``."""

from __future__ import annotations

import importlib
import sys
import textwrap
from contextlib import contextmanager

import pytest
import torch
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

import retrospect.eval as evaluate
import retrospect.train as train
from retrospect.config.registry import COMPONENT_PACKAGES
from retrospect.config.schema import register_configs
from retrospect.errors import ConfigValueError
from retrospect.tables import collect, figures
from test_config import compose_train
from test_heads import takes_its_config
from test_resume import TINY_SUMO

TINY_HEAD = '''
    """A throwaway head: the buffer's mean measured error, times a learned gain per future point, taken off."""

    from dataclasses import dataclass
    from typing import ClassVar

    import torch
    from torch import nn

    from retrospect.config.bounds import ranged
    from retrospect.config.options import options_config
    from retrospect.heads.base import RetrospectionHead


    @dataclass
    class TinyConfig:
        LABEL: ClassVar[str] = "Tiny (mean error)"
        _target_: str = "retrospect.heads.tiny.Tiny"
        _partial_: bool = True
        name: str = "tiny"
        init_gain: float = ranged(0.0, ge=0)


    CONFIG = TinyConfig


    class Tiny(RetrospectionHead):
        Config = TinyConfig

        def __init__(self, config=None, /, *, future_len: int, **options):  # of the system's shapes, T_f alone
            super().__init__()
            cfg = self.config = options_config(TinyConfig, config, options, "head.")
            self.gain = nn.Parameter(torch.full((future_len, 1), cfg.init_gain))

        def forward(self, loc, view):
            err = torch.stack([view.feature("err_x"), view.feature("err_y")], -1)  # (S, B, F, 2)
            seen = view.measured[..., None].to(err.dtype)
            mean = (err * seen).sum(1) / seen.sum(1).clamp_min(1.0)  # (S, F, 2)
            return (-self.gain * mean)[:, None].expand_as(loc)
'''

TINY_RUN = ["experiment=quick", "head=tiny", "B=2", "data.limit_train=16", "data.limit_val=8", "data.batch_size=8",
            "trainer.max_epochs=1", "logger=none", "trainer.enable_progress_bar=false", "~callbacks.model_summary",
            "+trainer.enable_model_summary=false", *TINY_SUMO]  # fmt: skip


@contextmanager
def throwaway_component(group: str, name: str, code: str, config: str, tmp_path, monkeypatch):
    """One module (in a folder added to the group's package path, as if dropped into src/retrospect/<package>/) and
    one config (conf/<group>/<name>.yaml in a folder on Hydra's search path) -> the search path override; both are
    gone afterwards."""
    package = importlib.import_module(COMPONENT_PACKAGES[group])
    folder = tmp_path / group
    folder.mkdir()
    (folder / f"{name}.py").write_text(textwrap.dedent(code))
    conf = tmp_path / "conf" / group
    conf.mkdir(parents=True)
    (conf / f"{name}.yaml").write_text(config)
    monkeypatch.setattr(package, "__path__", [*package.__path__, str(folder)])
    register_configs()
    try:
        yield f"hydra.searchpath=[file://{tmp_path / 'conf'}]"
    finally:
        sys.modules.pop(f"{package.__name__}.{name}", None)
        ConfigStore.instance().repo["schema"][group].pop(f"{name}.yaml", None)


@pytest.fixture
def tiny_head(tmp_path, monkeypatch):
    with throwaway_component("head", "tiny", TINY_HEAD, "defaults:\n  - /schema/head/tiny@_here_\n  - _self_\n",
                             tmp_path, monkeypatch) as override:  # fmt: skip
        yield override


def train_and_evaluate(overrides: list[str], tmp_path, monkeypatch) -> tuple:
    """Train through ``train.run``, then evaluate the checkpoint alone through ``eval.run`` (the commands' Hydra
    path, caches under tmp) -> (the trained system, the training record, the evaluation record)."""
    cfg = compose_train([*overrides, f"paths.cache_dir={tmp_path / 'cache'}"])
    OmegaConf.set_struct(cfg, False)
    cfg.paths.output_dir = str(tmp_path / "train")
    built = []
    build_system = train.build_system
    monkeypatch.setattr(train, "build_system", lambda c: built.append(build_system(c)) or built[-1])
    record = train.run(cfg)
    ckpt = record["checkpoint"] or str(tmp_path / "train" / "checkpoints" / "last.ckpt")
    eval_cfg = compose_train([f"ckpt_path={ckpt}", "logger=none", "trainer.enable_progress_bar=false",
                              f"paths.cache_dir={tmp_path / 'cache'}"], name="eval")  # fmt: skip
    OmegaConf.set_struct(eval_cfg, False)
    eval_cfg.paths.output_dir = str(tmp_path / "eval")
    (tmp_path / "eval").mkdir()  # Hydra makes the run directory of a command
    return built[0], record, evaluate.run(eval_cfg, [])


def test_a_new_head_is_one_module_and_one_config(tiny_head, tmp_path, monkeypatch):
    # its schema checks its options like every other: a wrong type fails at composition, a range after it
    with pytest.raises(Exception, match="init_gain"):
        compose_train(["head=tiny", "head.init_gain=abc", tiny_head])
    with pytest.raises(ConfigValueError, match="head.init_gain=-1.0"):
        train.validate_config(compose_train(["head=tiny", "head.init_gain=-1", tiny_head]))

    system, record, evaluated = train_and_evaluate([*TINY_RUN, tiny_head], tmp_path, monkeypatch)
    assert type(system.head).__name__ == "Tiny" and system.head.gain.shape == (system.future_len, 1)
    assert takes_its_config(type(system.head))  # its option declared once, in TinyConfig
    assert system.head.gain.abs().sum() > 0  # it trained (its output starts at zero)
    assert record["head"] == "tiny" and len(record["minADE"]) == system.hparams.num_steps
    assert evaluated["head"] == "tiny"
    torch.testing.assert_close(torch.tensor(evaluated["minADE"]), torch.tensor(record["minADE"]))

    # and the tables name it by the label its CONFIG declares
    assert collect.head_label("tiny") == figures.label("tiny") == "Tiny (mean error)"


def test_tables_label_heads_from_their_configs():
    assert [collect.head_label(h) for h in ("none", "ret_s", "ret_c")] == ["baseline (no retrospection)", "Ret-S", "Ret-C"]
    assert [figures.label(h) for h in ("none", "ret_s", "ret_c")] == ["baseline", "Ret-S", "Ret-C"]
    assert collect.head_label("not_a_head") == figures.label("not_a_head") == "not_a_head"  # results of a removed head
