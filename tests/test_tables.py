"""Tables from metrics.json files: the layout the sweeps write, relative gains, the buffer ablation."""

from __future__ import annotations

import json

from retrospect.tables.collect import collect_tables


def write_run(root, experiment, name, head, b, ade, model="LAformer"):
    d = root / experiment / name
    d.mkdir(parents=True)
    rec = {"dataset": "sumo", "head": head, "model": model, "K": 5, "B": b, "R": 3, "split": "val",
           "agent_dropout": 0.1 if experiment.startswith("ood") else 0.0, "minADE": ade,
           "minFDE": [2 * a for a in ade], "MR": [0.5, 0.4, 0.3], "metric_conventions": {"min_criterion": "ADE"}}
    (d / "metrics.json").write_text(json.dumps(rec))


def test_collect_writes_main_ood_and_buffer_tables(tmp_path):
    write_run(tmp_path, "main", "head=none", "none", 6, [1.0, 1.0, 1.0])
    write_run(tmp_path, "main", "head=ret_c", "ret_c", 6, [1.0, 0.8, 0.7])
    write_run(tmp_path, "ood", "head=ret_c", "ret_c", 6, [1.5, 1.1, 0.9])
    write_run(tmp_path, "buffer", "B=1,head=ret_c", "ret_c", 1, [1.0, 0.9, 0.9])
    text = collect_tables(tmp_path).read_text()
    assert "| Ret-C | 5 | 6 | 0.700 | -30.0 % |" in text
    assert "1.000 / 0.800 / 0.700 | 1.00 / 0.80 / 0.70 |" in text
    assert "Out-of-distribution" in text and "| Ret-C | 5 | 6 | 0.900 |" in text
    # the buffer table takes B=6 from the main sweep
    assert "| B=1 | B=6 |" in text and "| Ret-C | 0.900 | 0.700 |" in text
    assert (tmp_path / "main_per_step.png").stat().st_size > 5000


def test_collect_without_runs_says_what_to_do(tmp_path):
    import pytest

    with pytest.raises(FileNotFoundError, match="stage=run"):
        collect_tables(tmp_path)


def test_two_stage_sweeps_take_the_baseline_checkpoint(tmp_path):
    import pytest

    from retrospect.tables.__main__ import baseline_checkpoint, sweep_spec

    assert sweep_spec("main", ["experiment=x", "head=none"]) == (["experiment=x", "head=none"], "main", None)
    spec = {"overrides": ["head=ret_c"], "predictor_from": "main", "into": "main"}
    assert sweep_spec("main_heads", spec) == (["head=ret_c"], "main", "main")
    with pytest.raises(KeyError, match="sweep 'bad'"):
        sweep_spec("bad", {"overides": []})
    with pytest.raises(FileNotFoundError, match="expected one head=none run"):
        baseline_checkpoint(tmp_path, "main")
    write_run(tmp_path, "main", "head=none", "none", 6, [1.0, 1.0, 1.0])
    write_run(tmp_path, "main", "head=ret_c", "ret_c", 6, [1.0, 0.8, 0.7])
    ckpt = tmp_path / "main" / "head=none" / "checkpoints" / "last.ckpt"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"x")
    meta = tmp_path / "main" / "head=none" / "metrics.json"
    meta.write_text(json.dumps({**json.loads(meta.read_text()), "checkpoint": "/elsewhere/last.ckpt"}))
    assert baseline_checkpoint(tmp_path, "main") == ckpt  # found next to its metrics.json after a move


def test_tables_without_their_own_baseline_borrow_main(tmp_path):
    write_run(tmp_path, "main", "head=none", "none", 6, [1.0, 1.0, 1.0])
    write_run(tmp_path, "joint", "head=ret_s", "ret_s", 6, [1.0, 0.9, 0.8])
    text = collect_tables(tmp_path).read_text()
    assert "| Ret-S | 5 | 6 | 0.800 | -20.0 % |" in text


def test_two_stage_sweep_command_passes_the_baseline_and_writes_into_its_directory(tmp_path, monkeypatch):
    import retrospect.tables.__main__ as tables

    write_run(tmp_path, "main", "head=none", "none", 6, [1.0, 1.0, 1.0])
    ckpt = tmp_path / "main" / "head=none" / "checkpoints" / "last.ckpt"
    ckpt.parent.mkdir()
    ckpt.write_bytes(b"x")
    meta = tmp_path / "main" / "head=none" / "metrics.json"
    meta.write_text(json.dumps({**json.loads(meta.read_text()), "checkpoint": str(ckpt)}))
    calls = []
    monkeypatch.setattr(tables.subprocess, "run", lambda cmd, **kw: calls.append(cmd))
    spec = {"overrides": ["experiment=sumo_retro", "head=ret_s,ret_c"], "predictor_from": "main", "into": "main"}
    tables.run_sweep("main_heads", spec, ["trainer.max_epochs=1"], tmp_path)
    (cmd,) = calls
    assert cmd[1:4] == ["-m", "retrospect.train", "-m"] and "head=ret_s,ret_c" in cmd
    assert f"system.predictor_checkpoint='{ckpt}'" in cmd and "trainer.max_epochs=1" in cmd
    assert f"hydra.sweep.dir={tmp_path / 'main'}" in cmd
