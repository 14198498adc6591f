"""Latent memory (``models/memory.py``, LAformer ``model.memory=M``): off, it changes nothing (parameters, outputs,
checkpoints and model configs written before it existed); on, a step reads only earlier steps of its own rollout,
a fresh memory is the identity, it trains, and its option is range-checked."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from conftest import make_recording
from retrospect.data.batch import collate_rollouts
from retrospect.data.rollout import DiscardCounter, RolloutSpec, cut_rollouts
from retrospect.errors import ConfigValueError
from retrospect.models.base import StepInputs
from retrospect.models.laformer import LAformer
from retrospect.systems.closed_loop import ClosedLoopSystem
from retrospect.utils.checkpoints import PredictorCheckpointError, load_predictor_weights
from test_config import compose_train
from test_models import one_thread  # noqa: F401 - its autouse fixture (one torch thread) applies here too

REFERENCE = Path(__file__).parent / "fixtures" / "laformer_reference.pt"
SPEC = RolloutSpec(history=4, future=6, steps=5, stride=2, agent_radius=30.0, max_agents=6, max_lanes=10)
SMALL = {"_target_": "retrospect.models.laformer.LAformer", "num_modes": 3, "future_len": 6, "history_len": 4,
         "hidden_dim": 16, "fusion_heads": 2, "lane_heads": 2}  # fmt: skip


@pytest.fixture(scope="module")
def inputs() -> StepInputs:
    """Three synthetic rollouts of five steps, as the system feeds them to the predictor."""
    samples = list(cut_rollouts(make_recording(num_agents=8, num_steps=40, seed=2), SPEC, DiscardCounter(), hop=6))
    return StepInputs.from_batch(collate_rollouts(samples[:3], SPEC))


def laformer(memory: int = 0, seed: int = 0) -> LAformer:
    torch.manual_seed(seed)
    return LAformer(**{k: v for k, v in SMALL.items() if k != "_target_"}, memory=memory).eval()


def awake(model: LAformer) -> LAformer:
    """The memory's zero output layer randomised, as if trained, so that what it reads shows in the output."""
    torch.manual_seed(1)
    torch.nn.init.normal_(model.memory.attention.out.weight, std=0.3)
    return model


def loc(model: LAformer, x: StepInputs) -> torch.Tensor:
    with torch.no_grad():
        return model(x).loc


# ---------------------------------------------------------------------------------------------------- memory off
def test_memory_off_keeps_the_outputs_of_the_code_before_it():
    """The weights, inputs and outputs of a small LAformer written by the code before the option (commit 9e66e0f,
    tests/fixtures/make_laformer_reference.py): the same weights load strictly and give the same outputs, with or
    without the rollout structure the inputs now carry."""
    ref = torch.load(REFERENCE, weights_only=True)
    model = LAformer(**ref["config"]).eval()  # an old model config: no ``memory`` key
    model.load_state_dict(ref["state_dict"])  # strict: the same keys and shapes
    assert set(model.state_dict()) == set(ref["state_dict"])
    old = StepInputs(**ref["inputs"])
    s, r = 2, old.agent_history.shape[0] // 2
    rollout = dataclasses.replace(old, num_steps=r, transforms=torch.eye(3).repeat(s, r, r, 1, 1))
    for x in (old, rollout):
        with torch.no_grad():
            pred = model(x)
        # to rounding: the reference was written on another CPU, whose kernels sum in another order (bit-equal there)
        for name in ("loc", "scale", "logits"):
            torch.testing.assert_close(getattr(pred, name), ref[name], rtol=1e-5, atol=1e-6)
        assert "memory_entry" not in pred.aux


def test_memory_off_builds_no_parameters_and_the_same_initial_weights():
    torch.manual_seed(0)
    plain = LAformer(**{k: v for k, v in SMALL.items() if k != "_target_"})  # the constructor without the option
    off, on = laformer(0), laformer(3)
    assert off.state_dict().keys() == plain.state_dict().keys()
    assert all(torch.equal(v, plain.state_dict()[k]) for k, v in off.state_dict().items())
    # memory on adds only its own parameters, and every other one starts as without it
    extra = set(on.state_dict()) - set(off.state_dict())
    assert extra and all(k.startswith("memory.") for k in extra)
    assert all(torch.equal(v, on.state_dict()[k]) for k, v in off.state_dict().items())


def old_checkpoint(path: Path, model: LAformer, model_config: dict) -> Path:
    """A checkpoint as the code before the option wrote them: its hyperparameters (keys and values of a real one of
    experiment=sumo_converge, sizes shrunk), the model config without ``memory``."""
    hparams = {"model": model_config, "head": {"name": "none", "_target_": None, "future_len": 6, "buffer_size": 2,
                                               "dim": 64, "num_heads": 4, "num_layers": 1, "dropout": 0.0},
               "buffer_size": 2, "num_modes": 3, "num_steps": SPEC.steps, "future_len": 6,
               "optimizer": {"_target_": "torch.optim.Adam", "_partial_": True, "lr": 1e-3}, "scheduler": None,
               "metrics": {"min_criterion": "ADE", "miss_criterion": "FDE", "miss_threshold": 2.0},
               "buffer": {"store": "most_likely", "detach": True}, "head_loss_weight": 1.0,
               "head_trains_predictor": True, "predictor_checkpoint": None, "freeze_predictor": False,
               "figure_every_n_epochs": 3, "data_name": "synthetic", "data_config": None}  # fmt: skip
    state = {f"predictor.{k}": v for k, v in model.state_dict().items()}
    torch.save({"state_dict": state, "hyper_parameters": hparams, "pytorch-lightning_version": "2.5.0", "epoch": 0,
                "global_step": 0}, path)  # fmt: skip
    return path


def test_checkpoints_and_baselines_written_before_the_option_still_load(inputs, tmp_path):
    """A checkpoint with an old hyperparameter dict (its model config has no ``memory``) loads and predicts the same;
    as a baseline it fits a config with ``memory: 0`` (the composed default) and warm-starts one with memory on."""
    model = laformer(0, seed=5)
    path = old_checkpoint(tmp_path / "old.ckpt", model, dict(SMALL))
    loaded = ClosedLoopSystem.load_from_checkpoint(str(path), map_location="cpu")
    assert "memory" not in loaded.hparams.model
    assert torch.equal(loc(loaded.predictor.eval(), inputs), loc(model, inputs))
    baseline = laformer(0)
    load_predictor_weights(baseline, path, {**SMALL, "memory": 0})
    assert torch.equal(loc(baseline, inputs), loc(model, inputs))
    # a predictor with memory warm-starts from it: the memory fresh (zero output), so the same predictions
    warm = laformer(3, seed=9)
    load_predictor_weights(warm, path, {**SMALL, "memory": 3})
    assert torch.equal(loc(warm, inputs), loc(model, inputs))
    assert all(torch.equal(v, model.state_dict()[k]) for k, v in warm.state_dict().items() if not k.startswith("memory."))
    # the other way round (a checkpoint with memory into a predictor without) is a different predictor
    with_memory = old_checkpoint(tmp_path / "memory.ckpt", warm, {**SMALL, "memory": 3})
    with pytest.raises(PredictorCheckpointError, match=r"model keys \['memory'\] differ"):
        load_predictor_weights(laformer(0), with_memory, {**SMALL, "memory": 0})


# ---------------------------------------------------------------------------------------------------- memory on
def later_steps_changed(x: StepInputs, step: int) -> StepInputs:
    """``x`` with everything of the rollout steps after ``step`` changed, and the ground truth of every step."""
    s, r = x.transforms.shape[:2]
    late = torch.zeros(s, r, dtype=torch.bool)
    late[:, step + 1 :] = True
    rows = late.reshape(-1)
    changed = {}
    for name in ("agent_history", "lanes", "lane_attributes", "agent_size"):
        value = getattr(x, name).clone()
        value[rows] = value[rows] * 1.7 + 3.0
        changed[name] = value
    transforms = x.transforms.clone()
    transforms[:, step + 1 :, :, :2, 2] += 5.0  # frames of later steps moved: seen from them, and ...
    transforms[:, :, step + 1 :, :2, 2] -= 5.0  # ... seen from earlier ones
    return dataclasses.replace(x, **changed, transforms=transforms, target_future=x.target_future + 9.0)


@pytest.mark.parametrize("step", [0, 2])
def test_a_step_remembers_only_earlier_steps_of_its_own_rollout(inputs, step):
    model = awake(laformer(3))
    before = loc(model, inputs).view(3, SPEC.steps, 3, 6, 2)
    after = loc(model, later_steps_changed(inputs, step)).view(3, SPEC.steps, 3, 6, 2)
    assert torch.allclose(before[:, : step + 1], after[:, : step + 1], atol=1e-6, rtol=0)
    assert not torch.allclose(before[:, step + 1 :], after[:, step + 1 :], atol=1e-3)


def test_a_step_reads_what_the_earlier_steps_left(inputs):
    """Each rollout's own earlier steps matter (and only its own): change step 0 of rollout 1, and of all rollouts only
    rollout 1's later steps change; the step itself changes as it would without memory."""
    model = awake(laformer(2))
    x = inputs
    history = x.agent_history.clone()
    history[SPEC.steps] += 2.0  # rollout 1, step 0
    before = loc(model, x).view(3, SPEC.steps, -1)
    after = loc(model, dataclasses.replace(x, agent_history=history)).view(3, SPEC.steps, -1)
    moved = (before - after).abs().amax(-1)  # (S, R)
    assert torch.all(moved[[0, 2]] < 1e-6)
    assert torch.all(moved[1, :3] > 1e-3)  # step 0 itself, and steps 1 and 2 that remember it (memory=2)
    assert moved[1, 3:].max() < 1e-6  # steps 3 and 4 remember only steps 1..3


def test_a_fresh_memory_is_the_identity_and_it_trains(inputs):
    off, on = laformer(0), laformer(3)
    assert torch.equal(loc(off, inputs), loc(on, inputs))  # zero output layer; the rest initialised alike
    on.train()
    pred = on(inputs)
    on.loss(pred, inputs)["total"].backward()
    assert on.memory.attention.out.weight.grad.abs().sum() > 0
    assert pred.aux["memory_entry"].shape == (inputs.agent_history.shape[0], 3 * 16)


def test_the_memory_option_is_range_checked_and_composes():
    from retrospect.config.validation import validate_config

    cfg = compose_train(["model=laformer_nuscenes", "model.memory=6"])
    assert cfg.model.memory == 6
    assert compose_train(["model=laformer_argoverse"]).model.memory == 0
    with pytest.raises(ConfigValueError, match=r"model.memory=-1 is out of range"):
        validate_config(compose_train(["model=laformer_nuscenes", "model.memory=-1"]))


# ---------------------------------------------------------------------------------------------------- the table
def test_the_memory_table_compares_every_variant_with_the_plain_baseline(tmp_path):
    from retrospect.tables.collect import collect_tables
    from test_tables import scenario_errors, write_run

    runs = {("none", 0): 1.00, ("none", 6): 0.95, ("ret_c", 0): 0.90, ("ret_c", 6): 0.85}
    errors = {run: scenario_errors(ade, seed=run[1]) for run, ade in runs.items()}
    for (head, memory), ade in runs.items():
        write_run(tmp_path, "memory", f"head={head},model.memory={memory},seed=0", head, [ade + 0.2, ade + 0.1, ade],
                  memory=memory, per_scenario=errors[head, memory])  # fmt: skip
    text = collect_tables(tmp_path, {"memory": {"train": [], "title": "Memory"}}).read_text()
    rows = [line.split(" | ") for line in text.splitlines() if line.startswith("| ") and "minADE" not in line]
    assert [r[0] for r in rows] == ["| baseline (no retrospection)", "| memory (M=6)", "| Ret-C", "| Ret-C + memory (M=6)"]
    assert [r[5] for r in rows] == ["", "-5.0 %", "-10.0 %", "-15.0 %"]  # each against the plain baseline
    # and Ret-C + memory against Ret-C alone: what memory adds to retrospection (paired over the scenarios)
    note = next(line for line in text.splitlines() if "what memory adds" in line)
    added = (errors["ret_c", 6][:, -1] - errors["ret_c", 0][:, -1]).mean()
    assert note.startswith("Ret-C + memory (M=6) against Ret-C alone") and f"{added:+.3f} [" in note
    assert (tmp_path / "figures" / "memory_per_step.png").stat().st_size > 5_000
