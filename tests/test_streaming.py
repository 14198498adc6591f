"""Live retrospection (``retrospect.streaming``): frame-by-frame replay equals the offline closed-loop evaluation of
the same checkpoint, nothing that has not been measured reaches the buffer, and the state stays bounded.

Parity is checked against the offline samples themselves (``build_rollout`` + ``collate_rollouts`` +
``ClosedLoopSystem.rollout``): each sample's window is replayed from its first frame, its target named, and the
live predictions at all R steps are compared in world coordinates, with the same context agents per step (offline
a step keeps the agents within ``agent_radius`` of the target in its own history, ``data/batch.py``; live the same
rule on the frames seen so far). The one case the live predictor cannot follow is a rollout whose agent pool was
cut at ``max_agents`` (ranked by distances at all R steps, later ones included); such samples are left out, and
counted.
"""

from __future__ import annotations

import dataclasses
import json
from collections import defaultdict

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

import retrospect.train as train
from conftest import make_recording, shared_path
from retrospect.data.batch import collate_rollouts
from retrospect.data.rollout import DiscardCounter, RolloutSample, RolloutSpec
from retrospect.data.scenario import AgentType, Recording
from retrospect.errors import StreamingConfigError, StreamingInputError
from retrospect.heads.ret_c import RetCConfig
from retrospect.streaming.predictor import StreamingPredictor, TargetPolicy, spec_from_data_config, to_world
from retrospect.streaming.replay import recording_frames, replay
from retrospect.streaming.state import Frame
from retrospect.systems.closed_loop import ClosedLoopSystem
from test_config import CONF, compose_train

TINY_SUMO = [
    "data.source.train_networks=1", "data.source.val_networks=1", "data.source.duration=40",
    "data.source.warmup=30", "data.source.network_size=[3,3]", "data.source.num_workers=1",
    "data.source.progress=false",
]  # fmt: skip
# two optimizer steps: enough for the head's zero-initialised output layer to make the buffer matter
TINY_BUDGET = ["head=ret_c", "data.limit_train=16", "data.limit_val=8", "data.batch_size=8", "trainer.max_epochs=1",
               "optimizer.lr=1e-2", "logger=none", "trainer.enable_progress_bar=false", "~callbacks.model_summary",
               "+trainer.enable_model_summary=false"]  # fmt: skip
MODELS = {"gru": ["model=gru", "model.use_neighbours=false"], "laformer": ["model=laformer_nuscenes"]}
TOLERANCE = 5e-4  # metres, world coordinates: float32 rounding of frames hundreds of metres wide, through the model


# ---------------------------------------------------------------------------------------------------- helpers
def offline_world(system: ClosedLoopSystem, samples: list[RolloutSample], spec: RolloutSpec) -> np.ndarray:
    """The offline closed-loop output (S, R, K, F, 2) of ``samples``, in world coordinates."""
    batch = collate_rollouts(samples, spec)
    with torch.no_grad():
        _, final, _ = system.eval().rollout(batch)
    out = final.double().numpy()
    s, r, k, f, _ = out.shape
    rollout_frame = to_world(out.reshape(s * r, k, f, 2), batch.poses.double().numpy().reshape(s * r, 3))
    return to_world(rollout_frame.reshape(s, r * k * f, 2), batch.origin.numpy()).reshape(out.shape)


def window_of(sample: RolloutSample) -> tuple[str, int]:
    """(target agent id, first frame) from a source id ``<recording>/<agent>@<start>``."""
    name, start = sample.source_id.rsplit("@", 1)
    return name.rsplit("/", 1)[1], int(start)


def sample_agent_ids(recording: Recording, sample: RolloutSample, spec: RolloutSpec) -> list[str]:
    """The recording's ids of a sample's agents (target first), found by their tracks."""
    _, start = window_of(sample)
    w = spec.window
    xy = to_world(sample.tracks[None, :, :, :2].astype(np.float64).reshape(1, -1, 2), sample.origin[None])
    xy = xy.reshape(sample.num_agents, w, 2)
    valid, pos = recording.valid[:, start : start + w], recording.positions[:, start : start + w]
    ids = []
    for i in range(sample.num_agents):
        v = sample.valid[i]
        same = [j for j in np.flatnonzero((valid == v).all(1)) if np.abs(pos[j][v] - xy[i][v]).max() < 1e-2]
        assert len(same) == 1, f"{sample.source_id}: agent {i} matches {len(same)} tracks"
        ids.append(recording.agent_ids[same[0]])
    return ids


def replay_windows(predictor: StreamingPredictor, recording: Recording, samples: list[RolloutSample],
                   spec: RolloutSpec) -> dict[str, list]:  # fmt: skip
    """Replay every sample's window (one replay per first frame, its targets batched): source id -> the live
    predictions of its R steps."""
    groups = defaultdict(list)
    for s in samples:
        groups[window_of(s)[1]].append(s)
    out = {}
    last = spec.current_index(spec.steps - 1)
    for start, group in groups.items():
        predictor.policy = TargetPolicy("ids", tuple(window_of(s)[0] for s in group))
        live = defaultdict(list)
        replay(predictor, recording, start, start + last + 1,
               on_step=lambda frame, preds, seconds, live=live: [live[p.agent_id].append(p) for p in preds])  # fmt: skip
        for s in group:
            out[s.source_id] = live[window_of(s)[0]]
    return out


def full_pool(samples: list[RolloutSample], spec: RolloutSpec) -> list[RolloutSample]:
    """The samples whose agent pool reached ``max_agents``: it may have been cut using later steps' distances."""
    return [s for s in samples if s.num_agents >= spec.max_agents]


def compare(system, predictor, recording, samples, spec) -> dict[str, float]:
    """Asserts that every step of every sample has the live and the offline context agents and predictions alike;
    -> steps compared, of them ``narrowed`` where the step's context is smaller than the sample's agent pool (the
    per-step rule at work), and the largest difference in metres."""
    live = replay_windows(predictor, recording, samples, spec)
    offline = offline_world(system, samples, spec)
    # offline context per step: the agents with a valid point in that step's history (models/base.py's agent_mask)
    context = collate_rollouts(samples, spec).agent_history_valid.any(-1).numpy()  # (S, R, A)
    compared, narrowed, worst = 0, 0, 0.0
    for i, s in enumerate(samples):
        preds = live[s.source_id]
        assert [p.index for p in preds] == [window_of(s)[1] + spec.current_index(r) for r in range(spec.steps)]
        ids = sample_agent_ids(recording, s, spec)
        for r, p in enumerate(preds):
            expected = [ids[a] for a in np.flatnonzero(context[i, r])]
            assert p.context_ids[0] == expected[0] and set(p.context_ids) == set(expected), (
                f"{s.source_id} step {r}: live context {sorted(p.context_ids)} != offline {sorted(expected)}")
            diff = np.abs(p.modes - offline[i, r]).max()
            assert diff < TOLERANCE, f"{s.source_id} step {r}: live and offline differ by {diff:.2e} m"
            compared, narrowed, worst = compared + 1, narrowed + (len(expected) < s.num_agents), max(worst, diff)
    return {"steps": compared, "narrowed": narrowed, "worst": worst}


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    """One thread: small kernels on a busy machine wait far longer for a second thread than they compute."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


# ---------------------------------------------------------------------------------------------------- SUMO
@pytest.fixture(scope="module")
def sumo_runs(tmp_path_factory):
    """Tiny checkpoints of the real training command (in this process): GRU and the default LAformer."""
    cache = tmp_path_factory.mktemp("stream_cache")
    runs = {}
    for name, model in MODELS.items():
        cfg = compose_train([*TINY_BUDGET, *model, f"paths.cache_dir={cache}", *TINY_SUMO])
        OmegaConf.set_struct(cfg, False)
        cfg.paths.output_dir = str(tmp_path_factory.mktemp(f"stream_{name}"))
        record = train.run(cfg)
        runs[name] = record["checkpoint"]
    return runs


@pytest.fixture(scope="module")
def sumo_val(sumo_runs):
    """The validation recording and its offline samples, as the evaluation builds them (the checkpoint's data)."""
    system = ClosedLoopSystem.load_from_checkpoint(sumo_runs["gru"], map_location="cpu")
    datamodule = train.build_datamodule(system.hparams.data_config)
    store = datamodule.load_or_build("val")
    samples = [store[i] for i in range(len(store))]
    recording = datamodule.source.recording("val", 0, datamodule.seed)
    return recording, samples


def first_windows(recording: Recording, samples: list[RolloutSample], count: int) -> list[RolloutSample]:
    """The samples of the ``count`` earliest first frames whose target is measured at the window's first frame: a
    live track begins there, so its steps fall on the offline ones (a later window may begin in a gap of its
    target)."""
    index = {a: i for i, a in enumerate(recording.agent_ids)}
    usable = [s for s in samples if recording.valid[index[window_of(s)[0]], window_of(s)[1]]]
    starts = sorted({window_of(s)[1] for s in usable})[:count]
    return [s for s in usable if window_of(s)[1] in starts]


def assert_buffer_matters(predictor: StreamingPredictor, recording: Recording, samples: list[RolloutSample]) -> None:
    """The same replay with the head blind to its buffer differs by far more than the tolerance (so a wrong
    buffer could not pass for a right one)."""
    predictor.system.blank_buffer = True
    blind = replay_windows(predictor, recording, samples, predictor.spec)
    predictor.system.blank_buffer = False
    seeing = replay_windows(predictor, recording, samples, predictor.spec)
    gap = max(np.abs(a.modes - b.modes).max() for s in samples for a, b in zip(blind[s.source_id], seeing[s.source_id]))
    assert gap > 20 * TOLERANCE


@pytest.mark.parametrize("model", ["gru", "laformer"])
def test_sumo_replay_matches_the_offline_evaluation(model, sumo_runs, sumo_val):
    predictor = StreamingPredictor.from_checkpoint(sumo_runs[model])
    recording, samples = sumo_val
    samples = first_windows(recording, samples, 12)
    assert not full_pool(samples, predictor.spec)  # every sample comparable: the whole of each is checked
    assert len(samples) >= 20
    result = compare(predictor.system, predictor, recording, samples, predictor.spec)
    assert result["steps"] == len(samples) * predictor.spec.steps
    assert result["narrowed"] > 0  # some step has fewer context agents than its rollout's pool
    assert_buffer_matters(predictor, recording, samples[:4])


# ---------------------------------------------------------------------------------------------------- INTERACTION
INTERACTION_FILE = "DR_USA_Intersection_EP0/vehicle_tracks_000.csv.gz"


def system_for(data: dict, model: dict, buffer_size: int = 6, num_modes: int = 6) -> ClosedLoopSystem:
    """A closed-loop system with random weights (the head's output layer too, so its buffer matters)."""
    torch.manual_seed(0)
    f = data["future"]
    head = dataclasses.asdict(RetCConfig())
    model = {"num_modes": num_modes, "future_len": f, "history_len": data["history"], **model}
    system = ClosedLoopSystem(model=model, head=head, buffer_size=buffer_size, num_steps=data["steps"],
                              optimizer={}, scheduler=None,
                              metrics={"min_criterion": "ADE", "miss_criterion": "FDE", "miss_threshold": 2.0},
                              buffer={}, data_config=data)  # fmt: skip
    torch.nn.init.normal_(system.head.out.weight, std=0.05)
    return system.eval()


def interaction_setup():
    """One shared INTERACTION recording file as a source (all of it in train), the rollout options of
    ``data=interaction`` and the LAformer nuScenes preset's options (skips without the shared data)."""
    from retrospect.data.sources.interaction import InteractionSource

    root = shared_path("interaction")
    source = InteractionSource(root=str(root / "recorded_trackfiles"), map_dir=str(root / "maps"),
                               files=[INTERACTION_FILE], val_fraction=0.0)  # fmt: skip
    data = OmegaConf.to_container(OmegaConf.load(CONF / "data" / "interaction.yaml"))
    data = {k: v for k, v in data.items() if k not in ("defaults", "source", "cache_dir")}
    laformer = OmegaConf.to_container(OmegaConf.load(CONF / "model" / "laformer_nuscenes.yaml"))
    laformer = {k: v for k, v in laformer.items() if k != "defaults" and not str(v).startswith("${")}
    return source, data, laformer


@pytest.mark.parametrize("runtime", ["eager", "torchscript"])
def test_interaction_replay_matches_the_offline_rollouts(runtime):
    source, data, laformer = interaction_setup()
    system = system_for(data, laformer)
    predictor = StreamingPredictor(system, spec_from_data_config(data), runtime=runtime)
    spec = predictor.spec
    assert (spec.history, spec.future, spec.stride, spec.steps) == (10, 30, 5, 7)
    recording = next(iter(source.recordings("train")))
    samples = first_windows(recording, list(source.rollouts("train", spec, DiscardCounter(), seed=0)), 400)
    samples = samples[:: max(len(samples) // 24, 1)]  # a spread of targets and times
    assert not full_pool(samples, spec) and len(samples) >= 20
    result = compare(system, predictor, recording, samples, spec)
    assert result["steps"] == len(samples) * spec.steps and result["narrowed"] > 0
    assert_buffer_matters(predictor, recording, samples[:3])


# ---------------------------------------------------------------------------------------------------- causality
SYNTHETIC = {"history": 4, "future": 6, "steps": 5, "stride": 2, "agent_radius": 50.0, "max_agents": 8,
             "lane_radius": 40.0, "max_lanes": 20}  # fmt: skip
SMALL_LAFORMER = {"_target_": "retrospect.models.laformer.LAformer", "hidden_dim": 16, "fusion_heads": 2, "lane_heads": 2}
SMALL_GRU = {"_target_": "retrospect.models.gru_predictor.GRUPredictor", "hidden_dim": 16}


def live_run(predictor: StreamingPredictor, recording: Recording) -> list:
    out = []
    replay(predictor, recording, on_step=lambda frame, preds, seconds: out.extend(preds))
    return out


def with_changed_future(recording: Recording, after: int) -> Recording:
    """``recording`` with every measurement after frame ``after`` changed: moved, turned, sped up, two agents gone
    and one agent that was never there before."""
    rng = np.random.default_rng(1)
    pos, yaw, vel, valid = (a.copy() for a in (recording.positions, recording.headings, recording.velocities,
                                                recording.valid))  # fmt: skip
    late = slice(after + 1, None)
    pos[:, late] += rng.normal(0, 3.0, pos[:, late].shape)
    yaw[:, late] += rng.normal(0, 0.5, yaw[:, late].shape)
    vel[:, late] *= 1.5
    valid[:2, late] = False
    new = np.zeros_like(valid[:1])
    new[:, late] = True
    return dataclasses.replace(
        recording, positions=np.concatenate([pos, pos[2:3] + 4.0]), headings=np.concatenate([yaw, yaw[2:3]]),
        velocities=np.concatenate([vel, vel[2:3]]), valid=np.concatenate([valid, new]),
        sizes=np.concatenate([recording.sizes, recording.sizes[:1]]), types=np.concatenate([recording.types, [0]]),
        agent_ids=[*recording.agent_ids, "newcomer"])  # fmt: skip


def same_prediction(a, b) -> bool:
    return (a.agent_id, a.index, a.context_ids) == (b.agent_id, b.index, b.context_ids) and all(
        np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True)
        for k in ("modes", "probs", "past_present", "past_predictions", "past_truth", "past_measured")
    )


@pytest.mark.parametrize("after", [30, 31])  # a frame the targets are predicted at (every 2nd from 4), one between
def test_a_changed_future_changes_no_prediction_before_it(after):
    recording = make_recording(num_agents=8, num_steps=60)
    predictor = StreamingPredictor(system_for(SYNTHETIC, SMALL_LAFORMER, buffer_size=3), spec_from_data_config(SYNTHETIC))
    original = live_run(predictor, recording)
    changed = live_run(predictor, with_changed_future(recording, after))
    early = [p for p in original if p.index <= after]
    assert len(early) > 20 and sum(p.past_present.any() for p in early) > 10
    assert all(same_prediction(a, b) for a, b in zip(early, changed[: len(early)]))
    assert changed[len(early)].index > after  # ... and the first one after it does change
    assert not same_prediction(original[len(early)], changed[len(early)])


def test_the_buffer_holds_exactly_the_measured_points():
    recording = make_recording(num_agents=8, num_steps=60)
    recording.valid[0, [21, 26, 27]] = False  # a target missed frames: one of them a step of its own
    spec = spec_from_data_config(SYNTHETIC)
    predictor = StreamingPredictor(system_for(SYNTHETIC, SMALL_GRU, buffer_size=3), spec)
    preds = live_run(predictor, recording)
    made = {(p.agent_id, p.index): p for p in preds}
    index = {a: i for i, a in enumerate(recording.agent_ids)}
    f, s = spec.future, spec.stride
    checked = 0
    for p in preds:
        a = index[p.agent_id]
        for j in range(1, 4):
            then = p.index - j * s
            assert p.past_present[j - 1] == ((p.agent_id, then) in made)
            if not p.past_present[j - 1]:
                continue
            frames = then + 1 + np.arange(f)
            expected = (np.arange(f) < j * s) & recording.valid[a, np.minimum(frames, recording.num_steps - 1)]
            np.testing.assert_array_equal(p.past_measured[j - 1], expected)
            m = expected
            np.testing.assert_allclose(p.past_truth[j - 1][m], recording.positions[a, frames[m]], atol=1e-4)
            earlier = made[(p.agent_id, then)]
            stored = earlier.modes[earlier.probs.argmax()]  # the most likely corrected mode went into the buffer
            np.testing.assert_allclose(p.past_predictions[j - 1][m], stored[m], atol=1e-4)
            assert np.isnan(p.past_truth[j - 1][~m]).all()
            checked += int(m.sum())
    assert checked > 200
    assert ("veh0", 26) not in made and ("veh0", 22) in made  # no prediction where the target was not measured


@pytest.mark.parametrize("model", ["laformer", "laformer_memory", "gru"])
def test_the_torchscript_runtime_replays_like_eager(model):
    """Frozen traces, one per regime of input sizes: the same predictions, buffers and memory as the eager modules
    through the regimes of a drive (one target then two, one context agent and a few, one lane segment or three)."""
    config = {"laformer": SMALL_LAFORMER, "laformer_memory": {**SMALL_LAFORMER, "memory": 2}, "gru": SMALL_GRU}[model]
    data = {**SYNTHETIC, "agent_radius": 40.0, "lane_radius": 10.0, "max_lanes": 3}  # 1 to 5 agents, 1 to 3 lanes
    recording = make_recording(num_agents=12, num_steps=40)
    policy = TargetPolicy("ids", ("veh0", "veh2"))  # veh2 starts at frame 20: first one target per call, then two
    spec = spec_from_data_config(data)
    eager = StreamingPredictor(system_for(data, config, buffer_size=3), spec, policy)
    traced = StreamingPredictor(system_for(data, config, buffer_size=3), spec, policy, runtime="torchscript")
    a, b = live_run(eager, recording), live_run(traced, recording)
    assert len(a) == len(b) > 20 and sum(p.past_present.any() for p in a) > 10
    for x, y in zip(a, b):
        assert (x.agent_id, x.index, x.context_ids) == (y.agent_id, y.index, y.context_ids)
        np.testing.assert_allclose(y.modes, x.modes, atol=1e-4, rtol=0)
        np.testing.assert_allclose(y.probs, x.probs, atol=1e-5, rtol=0)
        np.testing.assert_array_equal(y.past_measured, x.past_measured)
    assert {1, 2, 3, 4, 5} <= {len(p.context_ids) for p in a}  # sizes traced exactly (<= 4) and one above
    traces, calls = len(traced.run_predictor.traces), len({p.index for p in a})
    assert 3 <= traces < calls  # several regimes, each traced once and reused
    assert not any(isinstance(m, torch.jit.ScriptModule) for m in traced.system.modules())  # eager modules untouched


class Branchy(torch.nn.Module):
    """A size branch of the kind a trace fixes: one column is summed, more are averaged and doubled."""

    def forward(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        return {"y": x.sum(-1) if x.shape[1] == 1 else x.mean(-1) * 2}


def test_the_runtime_traces_each_regime_and_keeps_the_latest():
    from retrospect.streaming.runtime import TracedModule

    module = Branchy().eval()
    runtime = TracedModule(module, max_traces=2)
    for batch, width in [(3, 1), (3, 2), (2, 9), (5, 12), (1, 1), (4, 3)]:
        x = torch.randn(batch, width)
        torch.testing.assert_close(runtime(x)["y"], module(x)["y"])
    # regimes: width 1, 2, "more than 4" (9 and 12, any batch), then 1 and 3 again: the two latest are kept
    assert [key[1][0][2] for key in runtime.traces] == [(1,), (3,)]


def test_realtime_replay_paces_the_frames():
    recording = dataclasses.replace(make_recording(num_steps=8), dt=0.05)
    predictor = StreamingPredictor(system_for(SYNTHETIC, SMALL_GRU, buffer_size=3), spec_from_data_config(SYNTHETIC))
    stats = replay(predictor, recording, realtime=True)
    assert stats.wall >= 7 * recording.dt  # frame 7 was not taken before its time
    assert stats.summary()["frames"] == 8


# ---------------------------------------------------------------------------------------------------- a long drive
def long_drive(frames: int, seed: int = 0):
    """Frames of a road where vehicles enter every few frames, drive 40-120 frames (missing some) and leave."""
    rng = np.random.default_rng(seed)
    alive: dict[str, dict] = {}
    count = 0
    for t in range(frames):
        if t % 10 == 0 and rng.random() < 0.9:  # on a common phase: one predictor call every 10 frames
            heading = rng.uniform(-np.pi, np.pi)
            alive[f"car{count}"] = {"xy": rng.uniform(-20, 20, 2), "heading": heading, "speed": rng.uniform(3, 12),
                                    "until": t + int(rng.integers(40, 120))}  # fmt: skip
            count += 1
        for agent in [a for a, s in alive.items() if s["until"] <= t]:
            del alive[agent]
        ids, xy, yaw, vel = [], [], [], []
        for agent, s in alive.items():
            v = s["speed"] * np.array([np.cos(s["heading"]), np.sin(s["heading"])])
            s["xy"] = s["xy"] + 0.1 * v
            if rng.random() < 0.05:
                continue  # a missed measurement
            ids.append(agent), xy.append(s["xy"]), yaw.append(s["heading"]), vel.append(v)
        n = len(ids)
        yield Frame(t, ids, np.reshape(xy, (n, 2)), np.asarray(yaw), np.reshape(vel, (n, 2)),
                    np.full(n, int(AgentType.VEHICLE)), np.tile([[4.5, 1.9]], (n, 1)))  # fmt: skip


def drive_and_measure(predictor: StreamingPredictor, frames: int, every: int) -> tuple[list[dict], int]:
    """Streams a long drive; -> (the predictor's state size after every ``every`` frames, predictions made)."""
    sizes, predicted = [], 0
    for frame in long_drive(frames):
        predicted += len(predictor.step(frame))
        if frame.index % every == every - 1:
            sizes.append(predictor.state_size())
    return sizes, predicted


def test_a_long_drive_keeps_the_state_bounded():
    data = {**SYNTHETIC, "stride": 10}
    predictor = StreamingPredictor(system_for(data, SMALL_GRU, buffer_size=3), spec_from_data_config(data))
    sizes, predicted = drive_and_measure(predictor, 10_000, every=500)
    assert predicted > 3_000
    later = sizes[2:]
    assert len({s["capacity"] for s in later}) == 1, "the slot arrays kept growing"
    assert max(s["agents"] for s in later) <= later[0]["capacity"] and max(s["targets"] for s in later) <= 40
    assert all(s["predictions"] <= 3 * s["targets"] for s in sizes)


# ---------------------------------------------------------------------------------------------------- bad input
def test_bad_frames_and_options_get_named_errors():
    predictor = StreamingPredictor(system_for(SYNTHETIC, SMALL_GRU, buffer_size=3), spec_from_data_config(SYNTHETIC))
    ok = next(recording_frames(make_recording()))
    with pytest.raises(StreamingInputError, match="frame 0: positions has shape"):
        predictor.step(dataclasses.replace(ok, positions=ok.positions[:-1]))
    with pytest.raises(StreamingInputError, match="agent id 'veh0' appears twice"):
        predictor.step(dataclasses.replace(ok, ids=["veh0"] * len(ok.ids)))
    bad = ok.headings.copy()
    bad[1] = np.nan
    with pytest.raises(StreamingInputError, match=f"headings of agent '{ok.ids[1]}' is not finite"):
        predictor.step(dataclasses.replace(ok, headings=bad))
    predictor.step(dataclasses.replace(ok, index=5))
    with pytest.raises(StreamingInputError, match="frame 5 after frame 5"):
        predictor.step(dataclasses.replace(ok, index=5))
    with pytest.raises(StreamingInputError, match="start=70"):
        next(recording_frames(make_recording(), start=70))
    with pytest.raises(StreamingConfigError, match="targets=ids needs target_ids"):
        TargetPolicy("ids")
    with pytest.raises(StreamingConfigError, match="not one of"):
        TargetPolicy("everyone")
    oracle = system_for(SYNTHETIC, SMALL_GRU, buffer_size=3)
    oracle.store_prediction = "best"
    with pytest.raises(StreamingConfigError, match="oracle choice"):
        StreamingPredictor(oracle, spec_from_data_config(SYNTHETIC))
    with pytest.raises(StreamingConfigError, match="runtime='jit' is not one of"):
        StreamingPredictor(oracle, spec_from_data_config(SYNTHETIC), runtime="jit")
    with pytest.raises(StreamingConfigError, match="does not fit the model"):
        StreamingPredictor(system_for(SYNTHETIC, SMALL_GRU), spec_from_data_config({**SYNTHETIC, "history": 3}))


# ---------------------------------------------------------------------------------------------------- the command
def test_the_replay_command_reports_latency_and_draws(sumo_runs, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "retrospect.stream", f"ckpt_path={sumo_runs['gru']}", "max_frames=30",
                           "threads=1", "animation.frames=12", f"hydra.run.dir={out}"],
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads((out / "stream.json").read_text())
    assert summary["dataset"] == "sumo" and summary["recording"] == "sumo/val/000" and summary["frames"] == 30
    assert summary["predictions"] > 0 and summary["step_ms_p99"] >= summary["step_ms_median"] > 0
    gif, still = out / "stream.gif", out / "stream_frame.png"
    assert gif.stat().st_size > 10_000 and still.stat().st_size > 10_000
    from PIL import Image

    assert Image.open(gif).n_frames == 12


def test_the_command_names_what_is_wrong(sumo_runs, tmp_path):
    import retrospect.stream as stream
    from retrospect.config.validation import validate_config
    from retrospect.errors import CheckpointError, ConfigValueError

    def composed(*overrides: str):
        cfg = compose_train(list(overrides), name="stream")
        OmegaConf.set_struct(cfg, False)
        cfg.paths.output_dir = str(tmp_path)
        return cfg

    validate_config(composed("ckpt_path=x.ckpt"))  # the shipped config passes
    with pytest.raises(ConfigValueError, match="threads=0 .*integer >= 1.*animation.fps=0"):
        validate_config(composed("ckpt_path=x.ckpt", "threads=0", "animation.fps=0"))
    with pytest.raises(CheckpointError, match="does not exist"):
        stream.run(composed(f"ckpt_path={tmp_path / 'missing.ckpt'}"))
    with pytest.raises(StreamingConfigError, match="recording=5"):
        stream.run(composed(f"ckpt_path={sumo_runs['gru']}", "recording=5"))
    with pytest.raises(StreamingConfigError, match="targets=ids needs target_ids"):
        stream.run(composed(f"ckpt_path={sumo_runs['gru']}", "targets=ids"))
    with pytest.raises(ConfigValueError, match="runtime='jit'"):
        validate_config(composed("ckpt_path=x.ckpt", "runtime=jit"))
    # the compiled runtime from the command line: the same targets predicted at the same frames as eager
    eager, traced = (stream.run(composed(f"ckpt_path={sumo_runs['gru']}", "max_frames=12", "threads=1", f"runtime={r}"))
                     for r in ("eager", "torchscript"))  # fmt: skip
    assert (eager["runtime"], traced["runtime"]) == ("eager", "torchscript")
    assert traced["predictions"] == eager["predictions"] > 0 and traced["state_after"] == eager["state_after"]


def test_the_still_frame_is_drawn_or_named(tmp_path):
    from retrospect.streaming.animation import AnimationRecorder, busiest_target, render

    recording = make_recording(num_agents=8, num_steps=30)
    predictor = StreamingPredictor(system_for(SYNTHETIC, SMALL_GRU, buffer_size=3), spec_from_data_config(SYNTHETIC))
    recorder = AnimationRecorder(max_frames=20, every=2)
    replay(predictor, recording, on_step=recorder.on_step)
    assert [s.frame.index for s in recorder.snapshots] == list(range(0, 30, 2))
    focus = busiest_target(recorder.snapshots)
    assert focus in recorder.snapshots[-1].predictions
    files = render(recorder.snapshots, recording.lanes, recording.dt, tmp_path / "frames", still=tmp_path / "still.png",
                   still_frame=20)  # fmt: skip
    assert len(files) == 16 and all(f.stat().st_size > 5_000 for f in files)
    with pytest.raises(StreamingConfigError, match="still_frame=21 is not one of the drawn frames"):
        render(recorder.snapshots, recording.lanes, recording.dt, None, still=tmp_path / "x.png", still_frame=21)
