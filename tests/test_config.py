"""Every option of every config group composes and instantiates; typos and wrong types fail at composition."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.errors import ConfigCompositionException, InstantiationException
from hydra.utils import instantiate
from omegaconf import OmegaConf
from omegaconf.errors import ConfigKeyError, ValidationError

from retrospect.config.schema import project_root, register_configs
from retrospect.errors import DataSourceError

CONF = Path(project_root()) / "conf"
register_configs()


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


def compose_train(overrides: list[str], name: str = "train"):
    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        return compose(config_name=name, overrides=overrides, return_hydra_config=False)


def resolved(cfg, tmp_path):
    OmegaConf.set_struct(cfg, False)
    cfg.paths.output_dir = str(tmp_path)
    return cfg


@pytest.mark.parametrize("data", options("data"))
def test_every_data_option_composes_and_instantiates(data, tmp_path):
    from retrospect.train import build_datamodule

    cfg = resolved(compose_train([f"data={data}"]), tmp_path)
    try:
        dm = build_datamodule(cfg.data)
    except InstantiationException as e:
        # a data set that is not on this machine must say so by name, with the setting to change
        cause = e.__cause__ or e
        while isinstance(cause, InstantiationException) and cause.__cause__ is not None:
            cause = cause.__cause__
        assert isinstance(cause, DataSourceError), f"unnamed error for absent data: {e!r}"
        assert "data.source." in str(cause), f"error does not say which setting to change: {cause}"
        return
    assert dm.spec.steps == cfg.data.steps and dm.name == cfg.data.name
    assert isinstance(dm.source.fingerprint(), dict)


#: physics references (models/physics.py): a fixed number of modes, no parameters
PHYSICS_K = {"constant_velocity": 1, "constant_velocity_heading": 1, "physics_fan": 5, "physics_oracle": 1}


@pytest.mark.parametrize("model", options("model"))
def test_every_model_option_instantiates(model, tmp_path):
    k = [f"K={PHYSICS_K[model]}"] if model in PHYSICS_K else []
    cfg = resolved(compose_train([f"model={model}", *k]), tmp_path)
    net = instantiate(cfg.model)
    assert net.num_modes == cfg.K and (sum(p.numel() for p in net.parameters()) > 0) == (model not in PHYSICS_K)


@pytest.mark.parametrize("head", options("head"))
def test_every_head_option_instantiates(head, tmp_path):
    from retrospect.heads.base import RetrospectionHead, build_head

    cfg = resolved(compose_train([f"head={head}", "B=3"]), tmp_path)
    node = OmegaConf.to_container(cfg.head, resolve=True)
    if node["_target_"] is None:
        assert head == "none"
    else:
        assert isinstance(build_head(node, future_len=12, buffer_size=3, num_modes=5), RetrospectionHead)


@pytest.mark.parametrize("group", ["trainer", "logger", "callbacks"])
def test_every_trainer_logger_callback_option_instantiates(group, tmp_path):
    for opt in options(group):
        cfg = resolved(compose_train([f"{group}={opt}"]), tmp_path)
        node = cfg[group]
        if group == "trainer":
            on_cpu = {"accelerator": "cpu"} if node.accelerator == "gpu" else {}  # trainer=gpu: tests/test_launchers.py
            assert instantiate(node, logger=False, enable_checkpointing=False, **on_cpu).max_epochs is not None
        else:
            for v in node.values():
                assert instantiate(v) is not None


@pytest.mark.parametrize("group", ["experiment", "debug", "eval"])
def test_every_experiment_debug_eval_option_composes(group, tmp_path):
    for opt in options(group):
        cfg = resolved(compose_train([f"{group}={opt}"]), tmp_path)
        assert cfg.data.name and cfg.trainer is not None


def test_eval_and_data_cli_configs_compose(tmp_path):
    cfg = compose_train(["ckpt_path=/x.ckpt", "eval=ood"], name="eval")
    assert cfg.eval.agent_dropout == 0.1
    cfg = compose_train(["data=sumo_av"], name="data_cli")
    assert cfg.data.name == "sumo_av"


@pytest.mark.parametrize(
    "override",
    ["data.rolout_steps=3", "K=abc", "data.steps=seven", "B=1.5", "head.dimm=3", "optimizer.learning_rate=1", "seeds=1"],
)
def test_typos_and_wrong_types_fail_at_composition(override):
    with pytest.raises((ConfigCompositionException, ConfigKeyError, ValidationError)):
        compose_train([override])


def test_b_k_and_future_have_one_route_each(tmp_path):
    """B goes to the system, K and T_f to the predictor; the system builds the head with them."""
    from retrospect.train import build_system

    cfg = resolved(compose_train(["B=2", "K=6", "head=ret_s", "data=sumo_av", "model=gru"]), tmp_path)
    assert not {"buffer_size", "future_len", "num_modes"} & set(cfg.head)
    system = build_system(cfg)
    assert (system.buffer_size, system.num_modes, system.future_len) == (2, 6, cfg.data.future) == (2, 6, 30)
    assert system.head.out.in_features == 2 * cfg.head.dim and system.head.out.out_features == 30 * 2
    assert not {"num_modes", "future_len"} & set(system.hparams)


def test_second_stage_experiment_demands_the_baseline_checkpoint():
    from retrospect.train import build_system

    cfg = compose_train(["experiment=sumo_retro"])
    assert cfg.system.freeze_predictor and cfg.head.name == "ret_c"
    with pytest.raises(ValueError, match="needs system.predictor_checkpoint=<baseline run>"):
        build_system(cfg)


def test_head_seed_seeds_only_a_head_on_a_frozen_predictor():
    from retrospect.config.validation import validate_config
    from retrospect.errors import ConfigValueError

    validate_config(compose_train(["experiment=sumo_retro", "head_seed=1000"]))  # two stages: the head's own seed
    with pytest.raises(ConfigValueError, match=r"head_seed=1000 seeds the head on a frozen predictor .*set "
                                               r"system.freeze_predictor=true"):  # fmt: skip
        validate_config(compose_train(["head_seed=1000"]))  # one stage: seed is the run's only seed
