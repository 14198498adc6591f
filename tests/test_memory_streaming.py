"""The streaming predictor with a predictor's latent memory (LAformer ``model.memory=M``): live replay equals the
offline closed-loop evaluation on SUMO and INTERACTION, the memory matters there (so a wrong one could not pass),
nothing after a frame changes a prediction before it, and each target's memory stays bounded and goes with it.

The replay and comparison helpers are tests/test_streaming.py's, so both files check parity by the same rules."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

import retrospect.train as train
from conftest import make_recording
from retrospect.data.rollout import DiscardCounter
from retrospect.streaming.predictor import StreamingPredictor, spec_from_data_config
from retrospect.streaming.state import Frame
from retrospect.systems.closed_loop import ClosedLoopSystem
from test_config import compose_train
from test_streaming import (
    SMALL_LAFORMER,
    SYNTHETIC,
    TINY_BUDGET,
    TINY_SUMO,
    TOLERANCE,
    drive_and_measure,
    first_windows,
    interaction_setup,
    live_run,
    offline_world,
    one_thread,  # noqa: F401 - its autouse fixture (one torch thread) applies here too
    replay_windows,
    same_prediction,
    system_for,
    with_changed_future,
)  # fmt: skip

MEMORY = 3


def awake(system: ClosedLoopSystem, std: float = 0.1) -> ClosedLoopSystem:
    """The memory's zero-initialised output layer randomised (a system with random weights), so memory shows."""
    torch.manual_seed(2)
    torch.nn.init.normal_(system.predictor.memory.attention.out.weight, std=std)
    return system


def comparable(samples: list, spec) -> list:
    """The samples whose agent pool stayed below ``max_agents``: offline, a full pool is ranked by the distances at
    all R steps, later ones included, which a live predictor cannot follow (tests/test_streaming.py)."""
    return [s for s in samples if s.num_agents < spec.max_agents]


def assert_parity(predictor: StreamingPredictor, recording, samples) -> None:
    """Every step of every sample: the live prediction equals the offline closed-loop one (world coordinates)."""
    spec = predictor.spec
    live = replay_windows(predictor, recording, samples, spec)
    offline = offline_world(predictor.system, samples, spec)
    assert all(len(live[s.source_id]) == spec.steps for s in samples)
    for i, s in enumerate(samples):
        for r, p in enumerate(live[s.source_id]):
            diff = np.abs(p.modes - offline[i, r]).max()
            assert diff < TOLERANCE, f"{s.source_id} step {r}: live and offline differ by {diff:.2e} m"


def assert_memory_matters(predictor: StreamingPredictor, recording, samples) -> None:
    """The same replay with the memory's output layer at zero (memory = identity) differs by far more than the
    tolerance."""
    out = predictor.system.predictor.memory.attention.out
    kept = out.weight.detach().clone(), out.bias.detach().clone()
    seeing = replay_windows(predictor, recording, samples, predictor.spec)
    with torch.no_grad():
        out.weight.zero_(), out.bias.zero_()
    blind = replay_windows(predictor, recording, samples, predictor.spec)
    with torch.no_grad():
        out.weight.copy_(kept[0]), out.bias.copy_(kept[1])
    gap = max(np.abs(a.modes - b.modes).max() for s in samples for a, b in zip(blind[s.source_id], seeing[s.source_id]))
    assert gap > 20 * TOLERANCE


@pytest.mark.parametrize("head", ["none", "ret_c"])
def test_sumo_replay_with_memory_matches_the_offline_evaluation(head, tmp_path_factory):
    """A tiny checkpoint of the real training command with memory (memory only, and Ret-C + memory)."""
    cfg = compose_train([*TINY_BUDGET, f"head={head}", "model=laformer_nuscenes", f"model.memory={MEMORY}",
                         f"paths.cache_dir={tmp_path_factory.getbasetemp() / 'memory_stream_cache'}", *TINY_SUMO])  # fmt: skip
    OmegaConf.set_struct(cfg, False)
    cfg.paths.output_dir = str(tmp_path_factory.mktemp(f"memory_{head}"))
    predictor = StreamingPredictor.from_checkpoint(train.run(cfg)["checkpoint"])
    assert predictor.memory_size == MEMORY
    datamodule = train.build_datamodule(predictor.system.hparams.data_config)
    store = datamodule.load_or_build("val")
    recording = datamodule.source.recording("val", 0, datamodule.seed)
    samples = comparable(first_windows(recording, [store[i] for i in range(len(store))], 12), predictor.spec)
    assert len(samples) >= 20
    assert_parity(predictor, recording, samples)
    assert_memory_matters(predictor, recording, samples[:4])


def test_interaction_replay_with_memory_matches_the_offline_rollouts():
    source, data, laformer = interaction_setup()
    system = awake(system_for(data, {**laformer, "memory": MEMORY}))
    predictor = StreamingPredictor(system, spec_from_data_config(data))
    spec = predictor.spec
    recording = next(iter(source.recordings("train")))
    samples = first_windows(recording, list(source.rollouts("train", spec, DiscardCounter(), seed=0)), 400)
    samples = comparable(samples[:: max(len(samples) // 12, 1)], spec)
    assert len(samples) >= 10
    assert_parity(predictor, recording, samples)
    assert_memory_matters(predictor, recording, samples[:3])


def test_a_changed_future_changes_no_remembered_prediction_before_it():
    recording, after = make_recording(num_agents=8, num_steps=60), 30
    system = awake(system_for(SYNTHETIC, {**SMALL_LAFORMER, "memory": MEMORY}, buffer_size=3), std=0.3)
    predictor = StreamingPredictor(system, spec_from_data_config(SYNTHETIC))
    original = live_run(predictor, recording)
    changed = live_run(predictor, with_changed_future(recording, after))
    early = [p for p in original if p.index <= after]
    assert len(early) > 20
    assert all(same_prediction(a, b) for a, b in zip(early, changed[: len(early)]))
    assert not same_prediction(original[len(early)], changed[len(early)])


def test_memory_stays_bounded_and_leaves_with_its_target():
    data = {**SYNTHETIC, "stride": 10}
    system = system_for(data, {**SMALL_LAFORMER, "memory": MEMORY}, buffer_size=2)
    predictor = StreamingPredictor(system, spec_from_data_config(data))
    sizes, predicted = drive_and_measure(predictor, 3_000, every=250)
    assert predicted > 800
    assert all(s["memory"] <= MEMORY * s["targets"] for s in sizes)
    assert max(s["targets"] for s in sizes) <= 40 and max(s["memory"] for s in sizes) > 2 * MEMORY
    empty = Frame(10_000, [], np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0, int), np.zeros((0, 2)))
    predictor.step(empty)
    assert predictor.state_size()["memory"] == 0  # every target left: nothing of their memory is kept
