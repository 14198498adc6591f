"""The OOD agent dropout is declared once (``AgentDropoutConfig``, extended by the data and the eval schemas) and
reaches the data module by one route: the eval node's options replace the data's. Data configs stored by
checkpoints before (flat ``agent_dropout*`` keys) pass the schema the checkpoint commands check them against and get
the very dropout the code before gave them, for every OOD command line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from retrospect.config.schema import DataConfig, EvalConfig
from retrospect.config.validation import range_problems
from retrospect.data.transforms import AgentDropout, AgentDropoutConfig
from retrospect.train import build_datamodule
from test_config import compose_train

BEFORE = json.loads((Path(__file__).parent / "fixtures" / "data_configs_before_issue10.json").read_text())
OOD_COMMAND_LINES = [[], ["eval=ood"], ["eval=ood_nearest"], ["eval=ood_leader"], ["eval.agent_dropout=1.0"],
                     ["eval.agent_dropout=0.3", "eval.agent_dropout_seed=7", "eval.agent_dropout_select=nearest"]]  # fmt: skip


def stored_sumo(tmp_path: Path, **changes) -> dict:
    data = json.loads(json.dumps(BEFORE["sumo"]["data"]).replace("<cache>", str(tmp_path / "cache")))
    return {**data, **changes}


def dropout_of_the_code_before(eval_node) -> AgentDropout:
    """What build_datamodule gave the data module before: the eval node's three keys, by name."""
    return AgentDropout(eval_node["agent_dropout"], eval_node["agent_dropout_seed"], eval_node["agent_dropout_select"])


def test_declared_once():
    names = [f.name for f in dataclasses.fields(AgentDropoutConfig)]
    assert names == ["agent_dropout", "agent_dropout_seed", "agent_dropout_select"]
    for schema in (DataConfig, EvalConfig):
        assert issubclass(schema, AgentDropoutConfig)
        assert not any(name in vars(schema).get("__annotations__", {}) for name in names), schema  # none redeclared


@pytest.mark.parametrize("overrides", OOD_COMMAND_LINES, ids=lambda o: " ".join(o) or "default")
def test_an_ood_command_line_sets_the_dropout_of_a_stored_data_config(overrides, tmp_path):
    cfg = compose_train([*overrides, "model=constant_velocity", "K=1"], name="eval")
    # trained with a dropout of its own: the evaluation's replaces it, as it did before
    data = stored_sumo(tmp_path, agent_dropout=0.2, agent_dropout_seed=5)
    dm = build_datamodule(data, cfg.eval)
    assert dm.agent_dropout == dropout_of_the_code_before(cfg.eval)
    assert build_datamodule(data).agent_dropout == AgentDropout(0.2, 5, "random")  # training: the data's own


@pytest.mark.parametrize("case", sorted(BEFORE))
def test_stored_data_configs_pass_the_data_schema(case):
    """eval, stream and submit check the stored config (with the command line's data.* on top) against DataConfig."""
    assert range_problems(OmegaConf.create(BEFORE[case]["data"]), "data.", DataConfig) == []


def test_a_dropout_out_of_range_is_named_with_its_node():
    bad = OmegaConf.create({"agent_dropout": 1.5, "agent_dropout_seed": 0, "agent_dropout_select": "random"})
    assert "data.agent_dropout=1.5" in " ".join(range_problems(bad, "data.", DataConfig))
    assert "eval.agent_dropout=1.5" in " ".join(range_problems(bad, "eval.", EvalConfig))
