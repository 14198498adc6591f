"""One route per value, and checkpoints written before it: the system owns B and reads K and T_f from its predictor,
builds the head with them, and loads the checkpoints of the code before (head config with ``future_len`` and
``buffer_size``, system arguments ``num_modes`` and ``future_len``) into the same modules with the same outputs. Also:
the predictor owns the loss of the corrected output, the predictor's inputs are built once per batch, and an
experiment takes any scheduler."""

from __future__ import annotations

import lightning
import pytest
import torch
from hydra.utils import instantiate

from retrospect.config.validation import validate_config
from retrospect.errors import ConfigValueError
from retrospect.eval import check_data_fits
from retrospect.models.base import StepInputs
from retrospect.models.gru_predictor import GRUPredictor
from retrospect.systems.closed_loop import ClosedLoopSystem
from retrospect.train import build_system
from test_config import compose_train, options
from test_system import STEPS, datamodule

#: The head state_dict keys and shapes of the code before (RetS / RetC, T_f=12, B=3, dim 16, one layer): unchanged.
OLD_HEAD_STATE = {
    "ret_s": {"tokenizer.empty": (16,), "tokenizer.mlp.0.weight": (16, 96), "tokenizer.mlp.0.bias": (16,),
              "tokenizer.mlp.2.weight": (16, 16), "tokenizer.mlp.2.bias": (16,), "tokenizer.mlp.3.weight": (16,),
              "tokenizer.mlp.3.bias": (16,), "encoder.layers.0.self_attn.in_proj_weight": (48, 16),
              "encoder.layers.0.self_attn.in_proj_bias": (48,), "encoder.layers.0.self_attn.out_proj.weight": (16, 16),
              "encoder.layers.0.self_attn.out_proj.bias": (16,), "encoder.layers.0.linear1.weight": (32, 16),
              "encoder.layers.0.linear1.bias": (32,), "encoder.layers.0.linear2.weight": (16, 32),
              "encoder.layers.0.linear2.bias": (16,), "encoder.layers.0.norm1.weight": (16,),
              "encoder.layers.0.norm1.bias": (16,), "encoder.layers.0.norm2.weight": (16,),
              "encoder.layers.0.norm2.bias": (16,), "out.weight": (24, 48), "out.bias": (24,)},
    "ret_c": {"tokenizer.empty": (16,), "tokenizer.mlp.0.weight": (16, 96), "tokenizer.mlp.0.bias": (16,),
              "tokenizer.mlp.2.weight": (16, 16), "tokenizer.mlp.2.bias": (16,), "tokenizer.mlp.3.weight": (16,),
              "tokenizer.mlp.3.bias": (16,), "query.0.weight": (16, 24), "query.0.bias": (16,),
              "query.2.weight": (16, 16), "query.2.bias": (16,), "query.3.weight": (16,), "query.3.bias": (16,),
              "blocks.0.norm_q.weight": (16,), "blocks.0.norm_q.bias": (16,), "blocks.0.norm_m.weight": (16,),
              "blocks.0.norm_m.bias": (16,), "blocks.0.norm_ff.weight": (16,), "blocks.0.norm_ff.bias": (16,),
              "blocks.0.attn.in_proj_weight": (48, 16), "blocks.0.attn.in_proj_bias": (48,),
              "blocks.0.attn.out_proj.weight": (16, 16), "blocks.0.attn.out_proj.bias": (16,),
              "blocks.0.ff.0.weight": (32, 16), "blocks.0.ff.0.bias": (32,), "blocks.0.ff.3.weight": (16, 32),
              "blocks.0.ff.3.bias": (16,), "out.weight": (24, 16), "out.bias": (24,)},
}  # fmt: skip

GRU = {"_target_": "retrospect.models.gru_predictor.GRUPredictor", "num_modes": 5, "future_len": 12, "history_len": 4,
       "hidden_dim": 32, "encoder_layers": 1, "use_neighbours": True}  # fmt: skip


def old_hparams(head: str) -> dict:
    """The hyperparameters as the code before wrote them (keys and layout of a real checkpoint, sizes shrunk)."""
    target = {"none": None, "ret_s": "retrospect.heads.ret_s.RetS", "ret_c": "retrospect.heads.ret_c.RetC"}[head]
    return {"model": dict(GRU),
            "head": {"name": head, "_target_": target, "future_len": 12, "buffer_size": 3, "dim": 16, "num_heads": 4,
                     "num_layers": 1, "dropout": 0.0},
            "buffer_size": 3, "num_modes": 5, "num_steps": STEPS, "future_len": 12,
            "optimizer": {"_target_": "torch.optim.Adam", "_partial_": True, "lr": 0.001, "weight_decay": 0.0},
            "scheduler": {"_target_": "torch.optim.lr_scheduler.StepLR", "_partial_": True, "step_size": 4, "gamma": 0.3},
            "metrics": {"min_criterion": "ADE", "miss_criterion": "FDE", "miss_threshold": 2.0},
            "buffer": {"store": "most_likely", "detach": True}, "head_loss_weight": 1.0, "head_trains_predictor": True,
            "predictor_checkpoint": None, "freeze_predictor": False, "figure_every_n_epochs": 3,
            "data_name": "synthetic", "data_config": None}  # fmt: skip


def new_system(head: str, *extra: str) -> ClosedLoopSystem:
    return build_system(compose_train(["model=gru", f"head={head}", "B=3", "K=5", "data.history=4", "data.future=12",
                                       f"data.steps={STEPS}", "head.dim=16", "head.num_layers=1", *extra]))  # fmt: skip


def write_old_checkpoint(path, system: ClosedLoopSystem, head: str) -> str:
    torch.save({"state_dict": system.state_dict(), "hyper_parameters": old_hparams(head), "epoch": 0, "global_step": 0,
                "pytorch-lightning_version": lightning.__version__}, path)  # fmt: skip
    return str(path)


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    dm = datamodule(tmp_path_factory.mktemp("data"))
    dm.setup()
    return next(iter(dm.val_dataloader()))


@pytest.mark.parametrize("head", ["none", "ret_s", "ret_c"])
def test_checkpoints_of_the_code_before_load_into_the_same_modules(head, batch, tmp_path):
    torch.manual_seed(0)
    reference = new_system(head).eval()
    for p in reference.parameters():  # trained-looking weights (the heads' output layers start at zero)
        torch.nn.init.normal_(p, std=0.1)
    loaded = ClosedLoopSystem.load_from_checkpoint(write_old_checkpoint(tmp_path / "old.ckpt", reference, head),
                                                   map_location="cpu").eval()  # fmt: skip
    state, expected = loaded.state_dict(), reference.state_dict()
    assert list(state) == list(expected) and all(torch.equal(state[k], v) for k, v in expected.items())
    if head != "none":
        assert {k: tuple(v.shape) for k, v in loaded.head.state_dict().items()} == OLD_HEAD_STATE[head]
    assert (loaded.buffer_size, loaded.num_modes, loaded.future_len, loaded.head_name) == (3, 5, 12, head)
    check_data_fits(loaded, {"history": 4, "future": 12, "steps": STEPS})  # what retrospect.eval checks first
    with torch.no_grad():
        (ref_losses, ref_pred, ref_final, _), (losses, pred, final, _) = reference.losses(batch), loaded.losses(batch)
    assert torch.equal(final, ref_final) and torch.equal(pred.logits, ref_pred.logits)
    assert losses.keys() == ref_losses.keys() and all(torch.equal(losses[k], ref_losses[k]) for k in losses)
    assert head == "none" or not torch.equal(final, pred.loc.view_as(final))  # the head acts


def test_a_baseline_checkpoint_of_the_code_before_gives_the_two_stage_predictor(batch, tmp_path):
    torch.manual_seed(0)
    baseline = new_system("none")
    for p in baseline.parameters():
        torch.nn.init.normal_(p, std=0.1)
    ckpt = write_old_checkpoint(tmp_path / "baseline.ckpt", baseline, "none")
    stage2 = new_system("ret_c", "system.freeze_predictor=true", f"system.predictor_checkpoint={ckpt}")
    stage2.load_predictor_checkpoint()
    assert all(torch.equal(v, baseline.predictor.state_dict()[k]) for k, v in stage2.predictor.state_dict().items())


def test_new_checkpoints_hold_each_value_once(tmp_path):
    system = new_system("ret_s")
    hparams = dict(system.hparams)
    assert "num_modes" not in hparams and "future_len" not in hparams and hparams["buffer_size"] == 3
    assert not {"buffer_size", "future_len", "num_modes"} & set(hparams["head"])
    path = tmp_path / "new.ckpt"
    torch.save({"state_dict": system.state_dict(), "hyper_parameters": hparams, "epoch": 0, "global_step": 0,
                "pytorch-lightning_version": lightning.__version__}, path)  # fmt: skip
    loaded = ClosedLoopSystem.load_from_checkpoint(str(path), map_location="cpu")
    assert list(loaded.state_dict()) == list(system.state_dict()) and loaded.head.out.in_features == 3 * 16


class L1Predictor(GRUPredictor):
    """A predictor whose corrected output is scored by its own rule (the mean L1 error of its most likely mode)."""

    def output_loss(self, loc, prediction, inputs):
        best = loc[torch.arange(loc.shape[0]), prediction.logits.argmax(-1)]
        l1 = ((best - inputs.target_future).abs().sum(-1) * inputs.target_future_valid).mean()
        return {"l1": l1, "total": l1}


def test_the_predictor_owns_the_loss_of_the_corrected_output(batch):
    system = new_system("ret_c", f"model._target_={__name__}.L1Predictor")
    losses, *_ = system.losses(batch)
    assert "head/l1" in losses and "head/reg" not in losses
    torch.testing.assert_close(losses["total"], losses["model/total"] + losses["head/l1"])
    laplace = new_system("ret_c")
    assert {"head/reg", "head/cls"} <= set(laplace.losses(batch)[0])


def test_the_predictor_inputs_are_built_once_per_batch(batch, monkeypatch):
    system = new_system("ret_c")
    calls = []
    from_batch = StepInputs.from_batch
    monkeypatch.setattr(StepInputs, "from_batch", staticmethod(lambda b: calls.append(1) or from_batch(b)))
    system.losses(batch)
    assert len(calls) == 1


@pytest.mark.parametrize("scheduler", options("scheduler"))
def test_an_experiment_takes_any_scheduler(scheduler):
    cfg = compose_train(["experiment=sumo_retro", f"scheduler={scheduler}"])
    validate_config(cfg)  # builds optimizer and scheduler on a probe parameter
    if scheduler != "none":
        optimizer = instantiate(cfg.optimizer)([torch.nn.Parameter(torch.zeros(1))])
        assert type(instantiate(cfg.scheduler)(optimizer)).__name__ == cfg.scheduler._target_.rsplit(".", 1)[-1]


def test_every_experiment_takes_another_scheduler_and_keeps_its_own_by_default():
    for experiment in options("experiment"):
        validate_config(compose_train([f"experiment={experiment}", "scheduler=cosine"]))
    steps = {e: compose_train([f"experiment={e}"]).scheduler.get("step_size")
             for e in ("sumo_main", "sumo_av_main", "interaction_main", "sumo_gru", "sumo_retro")}  # fmt: skip
    assert steps == {"sumo_main": 3, "sumo_av_main": 3, "interaction_main": 2, "sumo_gru": 4, "sumo_retro": 14}


def test_scheduler_options_without_a_scheduler_are_named():
    with pytest.raises(ConfigValueError, match=r"scheduler sets \['step_size'\] but names no _target_"):
        validate_config(compose_train(["scheduler=none", "+scheduler.step_size=3"]))
