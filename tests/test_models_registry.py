"""A new predictor is one module and one config: a throwaway predictor, written into tmp and found as a module of
``retrospect.models`` (no line anywhere else), composes, trains one epoch and evaluates from its checkpoint through
the commands' Hydra path. Its loss is the base class's default (its output scored as a corrected one)."""

from __future__ import annotations

import pytest
import torch
from hydra.utils import get_class

import retrospect.train as train
from retrospect.config.registry import config_modules
from retrospect.errors import ConfigValueError
from test_config import compose_train
from test_heads_registry import throwaway_component, train_and_evaluate
from test_resume import TINY_SUMO
from test_sources_config import takes_its_config

TINY_PREDICTOR = '''
    """A throwaway predictor: the target's current velocity carried on, plus learned offsets per mode."""

    from dataclasses import dataclass

    import torch
    from omegaconf import MISSING
    from torch import nn

    from retrospect.config.bounds import ranged
    from retrospect.config.options import options_config
    from retrospect.models.base import Prediction, Predictor
    from retrospect.models.layers import check_inputs


    @dataclass
    class TinyConfig:
        _target_: str = "retrospect.models.tiny.Tiny"
        num_modes: int = MISSING
        future_len: int = MISSING
        history_len: int = MISSING
        spread: float = ranged(1.0, gt=0)


    CONFIG = TinyConfig


    class Tiny(Predictor):
        Config = TinyConfig

        def __init__(self, config=None, /, **options):  # its options are its config's fields, declared once
            super().__init__()
            cfg = options_config(TinyConfig, config, options, "model.")
            num_modes, future_len = self.num_modes, self.future_len = cfg.num_modes, cfg.future_len
            self.history_len = cfg.history_len
            lateral = torch.linspace(-cfg.spread, cfg.spread, num_modes)[:, None] * torch.arange(1, future_len + 1) / future_len
            self.offsets = nn.Parameter(torch.stack([torch.zeros_like(lateral), lateral], -1))  # (K, F, 2)
            self.log_scale = nn.Parameter(torch.zeros(()))
            self.logits = nn.Parameter(torch.zeros(num_modes))

        def forward(self, inputs):
            check_inputs(inputs, self.history_len, "Tiny.forward")
            history = inputs.agent_history[:, 0]  # (N, H, 6): x, y, cos, sin, vx, vy
            step = history[:, -1, :2] - history[:, -2, :2]  # the last step's displacement
            ahead = step[:, None, None] * torch.arange(1, self.future_len + 1, device=step.device)[:, None]
            loc = ahead + self.offsets  # (N, K, F, 2)
            n = loc.shape[0]
            return Prediction(loc=loc, scale=self.log_scale.exp().expand_as(loc), logits=self.logits.expand(n, -1), aux={})
'''

TINY_RUN = ["experiment=quick", "model=tiny", "head=ret_c", "B=2", "K=3", "data.limit_train=16", "data.limit_val=8",
            "data.batch_size=8", "trainer.max_epochs=1", "logger=none", "trainer.enable_progress_bar=false",
            "~callbacks.model_summary", "+trainer.enable_model_summary=false", *TINY_SUMO]  # fmt: skip


TINY_CONFIG = """defaults:
  - /schema/model/tiny@_here_
  - _self_

_target_: retrospect.models.tiny.Tiny
num_modes: ${K}
future_len: ${data.future}
history_len: ${data.history}
spread: 2.0
"""


@pytest.fixture
def tiny_predictor(tmp_path, monkeypatch):
    with throwaway_component("model", "tiny", TINY_PREDICTOR, TINY_CONFIG, tmp_path, monkeypatch) as override:
        yield override


def test_the_predictors_keep_their_schema_names():
    """conf/model/*.yaml name schema/model/laformer, gru and physics (gru_predictor.py declares its name)."""
    assert {name: module.__name__ for name, module in config_modules("model").items()} == {
        "gru": "retrospect.models.gru_predictor", "laformer": "retrospect.models.laformer",
        "physics": "retrospect.models.physics"}  # fmt: skip


@pytest.mark.parametrize("name", ["gru", "laformer", "physics"])
def test_a_predictor_takes_its_config_and_declares_no_option_itself(name):
    schema = config_modules("model")[name].CONFIG
    cls = get_class(schema._target_)
    assert cls.Config is schema
    assert takes_its_config(cls)


def test_config_and_keywords_build_the_same_predictor():
    from retrospect.models.gru_predictor import GRUPredictor, GRUPredictorConfig

    options = dict(num_modes=3, future_len=6, history_len=4, hidden_dim=8)
    torch.manual_seed(0)
    by_keywords = GRUPredictor(**options)
    torch.manual_seed(0)
    by_config = GRUPredictor(GRUPredictorConfig(**options))
    assert by_config.config == by_keywords.config
    assert all(torch.equal(v, by_config.state_dict()[k]) for k, v in by_keywords.state_dict().items())
    with pytest.raises(ConfigValueError, match=r"model\.hidden_dimm is not an option of GRUPredictorConfig"):
        GRUPredictor(**options, hidden_dimm=4)
    with pytest.raises(ConfigValueError, match=r"model\.num_modes is required"):
        GRUPredictor(future_len=6, history_len=4)


def test_a_new_predictor_is_one_module_and_one_config(tiny_predictor, tmp_path, monkeypatch):
    # its schema checks its options like every other: a wrong type fails at composition, a range after it
    with pytest.raises(Exception, match="spread"):
        compose_train(["model=tiny", "model.spread=abc", tiny_predictor])
    with pytest.raises(ConfigValueError, match="model.spread=-1.0"):
        train.validate_config(compose_train(["model=tiny", "model.spread=-1", tiny_predictor]))

    system, record, evaluated = train_and_evaluate([*TINY_RUN, tiny_predictor], tmp_path, monkeypatch)
    assert type(system.predictor).__name__ == "Tiny" and system.num_modes == 3  # the head is built with its K, T_f
    assert system.head.out.weight.shape[0] == 2 * system.future_len
    assert system.predictor.log_scale.item() != 0.0  # it trained, on the default loss
    assert record["model"] == "Tiny" and record["K"] == 3 and len(record["minADE"]) == system.hparams.num_steps
    assert evaluated["model"] == "Tiny" and evaluated["head"] == "ret_c"
    torch.testing.assert_close(torch.tensor(evaluated["minADE"]), torch.tensor(record["minADE"]))
