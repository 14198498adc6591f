"""Markdown tables (and, through ``figures``, PNGs) from the published ``metrics.json`` of every sweep.

Table kinds (the ``table`` key of a sweep in conf/tables.yaml): ``main`` (models × seeds: mean ± std, the
difference to the baseline with a paired bootstrap 95 % interval, per-step curves; OOD tables also give the share
of the baseline's degradation each head avoids), ``curve`` (a baseline's validation curve until it stopped),
``budget`` (the gain against the predictor's training epochs; with ``drivers``, followed by what the gain follows
among the validation targets' hidden driver traits, tables/drivers.py; a main table with ``repeats`` is followed by
the same-agent test of its gain), ``buffer`` (the buffer-length ablation) and
``physics`` (references drawn into every table of their data set).
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import pandas as pd
from omegaconf import DictConfig, OmegaConf

from retrospect import heads
from retrospect.tables import figures
from retrospect.tables.drivers import DRIVERS_FILE, drivers_table, head_seed_agreement, repeats_table, seed_agreement
from retrospect.tables.record import stale_records
from retrospect.tables.stats import (
    BY_SCENARIO,
    BY_TRACK,
    Interval,
    bootstrap_interval,
    bounds,
    change_of_differences,
    interval_text,
    load_per_scenario,
    mean_std,
    paired_differences,
    track_ids,
)


def head_label(head: str) -> str:
    """A head's row label: its ``CONFIG.LABEL`` (retrospect.heads), else its name."""
    return "baseline (no retrospection)" if head == "none" else heads.head_label(head)


def run_label(head: str, memory: int) -> str:
    """A row's name: its head, and the predictor's latent memory where it has one (LAformer ``model.memory``)."""
    if not memory:
        return head_label(head)
    return f"memory (M={memory})" if head == "none" else f"{head_label(head)} + memory (M={memory})"


def is_baseline(r: dict) -> bool:
    """A run without retrospection and without memory: what the other rows of its table are compared with."""
    return r["head"] == "none" and not r.get("memory")


def load_records(results_dir: Path) -> dict[str, list[dict]]:
    """Sweep directory -> its run records (metrics.json contents, with ``run_dir`` added)."""
    records: dict[str, list[dict]] = {}
    for path in sorted(results_dir.glob("*/*/metrics.json")):
        rec = json.loads(path.read_text())
        rec["run_dir"] = str(path.parent)
        records.setdefault(path.parent.parent.name, []).append(rec)
    return records


def group(recs: list[dict]) -> dict[tuple, list[dict]]:
    """Runs of the same configuration (model, head, B, K, memory) over seeds; a physics reference's model is its
    config (several share one class: constant velocity, the devkit's, PhysicsOracle)."""
    out: dict[tuple, list[dict]] = defaultdict(list)
    for r in recs:
        physics = r.get("physics", False)
        model = figures.physics_label(r) if physics else r.get("model")
        out[(physics, model, r["head"], r["B"], r["K"], r.get("memory", 0))].append(r)
    return dict(sorted(out.items(), key=lambda kv: (not kv[0][0], figures.head_rank(kv[0][2]), kv[0][3], kv[0][5])))


def _pm(values: list[float], digits: int = 3) -> str:
    m, s, n = mean_std(values)
    return f"{m:.{digits}f} ± {s:.{digits}f}" if n > 1 else f"{m:.{digits}f}"


def _steps(runs: list[dict]) -> list[float]:
    return pd.DataFrame([r["minADE"] for r in runs]).mean().tolist()


def baseline_of(runs: list[dict], pool: list[dict]) -> list[dict]:
    """The baseline runs (head=none, no memory) of the same predictor (model) and data among ``pool``: those of the
    runs' seeds where there are any (a head trained on fewer seeds than its baseline so far is compared with the
    baseline of its own seeds, not with the mean over all)."""
    model, data, k = runs[0].get("model"), runs[0]["dataset"], runs[0]["K"]
    base = [r for r in pool if is_baseline(r) and r.get("model") == model and r["dataset"] == data and r["K"] == k]
    seeds = {r.get("seed") for r in runs}
    return [r for r in base if r.get("seed") in seeds] or base


def seed_pairs(runs: list[dict], base: list[dict]) -> list[tuple[Path, Path]] | None:
    """Each run with the baseline of its own training seed; None where a run's seed has none (a difference to
    another seed's baseline is not paired: the scenarios are the same, the predictor is not)."""
    by_seed = {b.get("seed"): b for b in base}
    if any(r.get("seed") not in by_seed for r in runs):
        return None
    return [(Path(r["run_dir"]), Path(by_seed[r.get("seed")]["run_dir"])) for r in runs]


def difference_interval(runs: list[dict], base: list[dict]) -> Interval | None:
    """The paired bootstrap 95 % interval of the runs' final-step minADE difference to their baseline (same seeds,
    same validation scenarios); None where the per-scenario files or a seed's baseline are missing."""
    pairs = seed_pairs(runs, base)
    diff = paired_differences(pairs)
    return None if diff is None else bootstrap_interval(diff, clusters=resampled_clusters(runs, pairs))


def resampled_clusters(runs: list[dict], pairs: list[tuple[Path, Path]]):
    """What the runs' intervals resample together: each scenario's track where their sweep says ``bootstrap: track``
    (windows of a track that overlap in time), else None (each scenario alone)."""
    return track_ids(load_per_scenario(pairs[0][0])[0]) if runs[0].get("bootstrap") == BY_TRACK else None


def difference_cell(runs: list[dict], base: list[dict]) -> str:
    """``difference_interval`` as a table cell; empty where it cannot be computed."""
    iv = difference_interval(runs, base)
    return "" if iv is None else interval_text(iv)


def missed_text(missed: dict) -> str:
    """What an OOD evaluation hid (a metrics.json's ``agents_missed``), as the tables and ``compare`` write it."""
    return (f"{missed['agents_missed']:,} of {missed['agents']:,} non-target agents missed "
            f"({100 * missed['agents_missed'] / max(missed['agents'], 1):.1f} %), in "
            f"{missed['rollouts_missing_agents']:,} of {missed['rollouts']:,} rollouts")  # fmt: skip


def main_table(title: str, recs: list[dict], pool: list[dict], reference: list[dict] | None = None) -> str:
    """One row per configuration, physics references first; ``reference``: the in-distribution runs (OOD tables)."""
    lines = [f"### {title}", "",
             "| model | K | B | seeds | minADE (final step) | vs. baseline | difference, 95 % CI (m) | minFDE | MR | "
             "minADE per step | per step / baseline |", "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    notes = []
    for (physics, _model, head, b, k, memory), runs in group(recs).items():
        base = baseline_of(runs, pool)
        base_steps = _steps(base) if base else None
        rel = ci = ratios = ""
        if base and not is_baseline(runs[0]):
            rel = f"{100 * (mean_std([r['minADE'][-1] for r in runs])[0] / base_steps[-1] - 1):+.1f} %"
            ratios = " / ".join(f"{a / c:.2f}" for a, c in zip(_steps(runs), base_steps))
            ci = difference_cell(runs, base)
        label = f"physics: {figures.physics_label(runs[0])}" if physics else run_label(head, memory)
        final = {m: _pm([r[m][-1] for r in runs]) for m in ("minADE", "minFDE", "MR")}
        per_step = " / ".join(f"{v:.3f}" for v in _steps(runs))
        lines.append(f"| {label} | {k} | {b if head != 'none' else '-'} | {len(runs)} | {final['minADE']} | {rel} | "
                     f"{ci} | {final['minFDE']} | {final['MR']} | {per_step} | {ratios} |")  # fmt: skip
        if reference is not None and not physics:
            notes.append(recovery_note(head, runs, base, reference))
        if memory and head != "none" and not physics:
            notes.append(memory_note(head, memory, runs, recs))
    first = next((r for r in recs if not r.get("physics")), recs[0])
    if reference is None and not first.get("blank_buffer"):
        notes.append(seed_note(group(recs), pool))
    conv = first.get("metric_conventions", {})
    dropout = f"{first.get('agent_dropout', 0.0)} ({first.get('agent_dropout_select', 'random')})"
    if missed := next((r["agents_missed"] for r in recs if r.get("agents_missed")), None):  # the same for every model
        dropout += f": {missed_text(missed)}"
    trained = [r for r in recs if not r.get("physics")]
    seeds = sorted({r.get("seed", 0) for r in trained})
    epochs = {s: sorted({r["predictor_epochs"] for r in trained if r.get("seed", 0) == s and r.get("predictor_epochs")})
              for s in seeds}  # fmt: skip
    epochs_text = ", ".join(f"{'/'.join(map(str, e))} (seed {s})" if len(seeds) > 1 else "/".join(map(str, e))
                            for s, e in epochs.items() if e)  # fmt: skip
    unit = "tracks, all windows of a track together" if first.get("bootstrap") == BY_TRACK else "scenarios"
    seeds_text = (f" Training seed{'s' * (len(seeds) > 1)} {', '.join(map(str, seeds))} (mean ± std over seeds); the "
                  f"interval is a paired bootstrap (2,000 resamples of the validation {unit}) of the final-step "
                  "minADE difference to the baseline." if seeds else " Nothing trained.")  # fmt: skip
    lines += ["", f"Data `{first['dataset']}`, split `val`, agent dropout {dropout}"
              + (", buffer hidden (diagnostic)" if first.get("blank_buffer") else "")
              + (f"; predictor checkpoint after {epochs_text} epochs" if epochs_text else "")
              + f"; metric conventions {conv}." + seeds_text]
    return "\n".join(lines + [n for n in notes if n] + [""])


def seed_note(groups: dict[tuple, list[dict]], pool: list[dict]) -> str:
    """Whether the per-scenario error and gain of a table repeat across training seeds (tables/drivers.py), for its
    heads of one configuration each (no memory, one B)."""
    heads = [(key[2], runs) for key, runs in groups.items() if not key[0] and key[2] != "none" and not key[5]]
    names = [h for h, _ in heads]
    single = {h: runs for h, runs in heads if names.count(h) == 1}
    return seed_agreement(baseline_of(next(iter(single.values())), pool), single) if single else ""


def memory_note(head: str, memory: int, runs: list[dict], recs: list[dict]) -> str:
    """What memory adds on top of a head: the paired difference to the same head without memory (same seeds)."""
    alone = [r for r in recs if r["head"] == head and not r.get("memory") and r["B"] == runs[0]["B"]
             and r.get("model") == runs[0].get("model")]
    cell = difference_cell(runs, alone) if alone else ""
    if not cell:
        return ""
    return (f"\n{run_label(head, memory)} against {head_label(head)} alone (what memory adds to retrospection), "
            f"final-step minADE difference, 95 % CI: {cell} m.")  # fmt: skip


def recovery_note(head: str, runs: list[dict], base: list[dict], reference: list[dict]) -> str:
    """The share of the baseline's OOD degradation (final step) that this head does not suffer, with paired
    intervals of the degradation and of what the head avoids of it (same scenarios with and without the shift)."""
    if head == "none" or not base:
        return ""
    ref_base = [r for r in reference if r["head"] == "none" and r.get("model") == runs[0].get("model")]
    ref_head = [r for r in reference if r["head"] == head and r["B"] == runs[0]["B"]]
    if not ref_base or not ref_head:
        return ""
    final = lambda rs: mean_std([r["minADE"][-1] for r in rs])[0]  # noqa: E731
    d_base, d_head = final(base) - final(ref_base), final(runs) - final(ref_head)
    degradation = difference_interval(base, ref_base)
    measured = f" (95 % CI {bounds(degradation)})" if degradation is not None else ""
    if d_base <= 0 or (degradation is not None and degradation.contains_zero):
        return (f"\n{head_label(head)}: the baseline does not measurably degrade here ({d_base:+.3f} m{measured}), so "
                "there is no share of a degradation to recover.")  # fmt: skip
    pairs = seed_pairs(runs, base)
    change = change_of_differences(pairs, seed_pairs(ref_head, ref_base))
    if change is None:
        avoided = ""
    else:
        avoided_iv = bootstrap_interval(-change, clusters=resampled_clusters(runs, pairs))
        avoided = f" ({-change.mean():+.3f} m, 95 % CI {bounds(avoided_iv)})"
    return (f"\n{head_label(head)}: the baseline degrades by {d_base:+.3f} m{measured} at the final step, "
            f"{head_label(head)} by {d_head:+.3f} m: it avoids {100 * (1 - d_head / d_base):.0f} % of the "
            f"degradation{avoided}.")  # fmt: skip


def physics_rows(refs: list[dict], columns: int, at: int = 1) -> list[str]:
    """The physics references as the first rows of a table of ``columns`` columns: the label, then the final-step
    minADE in column ``at``."""
    rows = []
    for r in refs:
        value = f"{r['minADE'][-1]:.3f}"
        cells = [value if i == at else "-" for i in range(1, columns)]
        rows.append(f"| physics: {figures.physics_label(r)} | " + " | ".join(cells) + " |")
    return rows


def curve_table(title: str, recs: list[dict], refs: list[dict]) -> str:
    lines = [f"### {title}", "", "| seed | epochs | best val minADE (final step) | last epoch's change | "
             "stopped by | learning-rate schedule | val minADE by epoch |", "|---|---|---|---|---|---|---|",
             *physics_rows(refs, 7, at=2)]  # fmt: skip
    runs = [(r, run_config(r)) for r in sorted(recs, key=lambda r: r.get("seed", 0))]
    for r, config in runs:
        curve = figures.read_curve(r)
        if curve is None:
            continue
        v = curve["val/minADE"].tolist()
        change = f"{100 * (v[-1] / min(v[:-1]) - 1):+.2f} %" if len(v) > 1 else "-"
        lines.append(f"| {r.get('seed')} | {len(v)} | {r['minADE'][-1]:.3f} | {change} | {stopped_by(config, len(v))} "
                     f"| {schedule(config)} | {' / '.join(f'{x:.3f}' for x in v)} |")  # fmt: skip
    stops = sorted({s for _, config in runs if (s := early_stopping(config))})
    rule = f"; EarlyStopping stops once {' / '.join(stops)}" if stops else ""
    return "\n".join(lines + ["", f"Last epoch's change: its val minADE against the best before it{rule}.", ""])


def run_config(rec: dict) -> DictConfig:
    """The run's composed config as published beside its metrics (empty where there is none)."""
    path = Path(rec["run_dir"]) / "config.yaml"
    return OmegaConf.load(path) if path.is_file() else OmegaConf.create()


def early_stopping(config: DictConfig) -> str:
    """The run's stopping rule: '3 epochs in a row miss the best by 0.01 m'."""
    stop = (config.get("callbacks") or {}).get("early_stopping")
    return f"{stop.patience} epochs in a row miss the best by {stop.min_delta:g} m" if stop else ""


def stopped_by(config: DictConfig, epochs: int) -> str:
    """Why the training ended: EarlyStopping before its epoch limit, or the limit (where a schedule may end it)."""
    limit = (config.get("trainer") or {}).get("max_epochs")
    if limit is None:
        return "-"
    return "EarlyStopping" if epochs < limit else f"its epoch limit ({limit})"


def schedule(config: DictConfig) -> str:
    """The learning-rate scheduler's class, e.g. 'ReduceLROnPlateau' or 'CosineAnnealingLR'."""
    if "scheduler" not in config:
        return "-"
    target = (config.scheduler or {}).get("_target_")
    return target.rsplit(".", 1)[-1] if target else "constant"


def budget_table(title: str, recs: list[dict], refs: list[dict]) -> str:
    """Rows: the predictor's training epochs; columns: baseline and each head, with the relative gain."""
    heads = sorted({r["head"] for r in recs if r["head"] != "none"}, key=figures.head_rank)
    rows = figures.budget_rows(recs)
    columns = ["predictor epochs", "baseline", *(c for h in heads for c in (head_label(h), "gain", "difference, 95 % CI (m)"))]
    lines = [f"### {title}", "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns),
             *physics_rows(refs, len(columns))]  # fmt: skip
    runs_at = defaultdict(list)  # (predictor epochs, head) -> runs
    for r in recs:
        if r.get("predictor_epochs"):
            runs_at[int(r["predictor_epochs"]), r["head"]].append(r)
    for epochs, row in rows.items():
        base = row.get("none")
        cells = []
        for h in heads:
            v = row.get(h)
            paired = v is not None and base and runs_at[epochs, "none"]
            cells += [f"{v:.3f}" if v is not None else "-",
                      f"{100 * (v / base - 1):+.1f} %" if v is not None and base else "-",
                      (difference_cell(runs_at[epochs, h], runs_at[epochs, "none"]) or "-") if paired else "-"]  # fmt: skip
        lines.append("| " + " | ".join([str(epochs), f"{base:.3f}" if base else "-", *cells]) + " |")
    return "\n".join(lines + ["", "Final-step val minADE of the baseline after that many epochs and of each head trained "
                              "on that checkpoint, frozen (two-stage); the last row is the converged baseline.", ""])  # fmt: skip


def hidden_budget_table(title: str, recs: list[dict], refs: list[dict], hidden: list[dict]) -> str:
    """Rows: the predictor's training epochs; per head: final-step minADE with its buffer and with it hidden, the
    paired difference (what the buffer adds) and the share of the head's gain over the baseline that needs the buffer."""
    heads = sorted({r["head"] for r in hidden}, key=figures.head_rank)
    columns = ["predictor epochs", "baseline", *(c for h in heads for c in (
        head_label(h), "buffer hidden", "the buffer adds, 95 % CI (m)", "share of the gain"))]  # fmt: skip
    lines = [f"### {title}", "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns),
             *physics_rows(refs, len(columns))]  # fmt: skip
    runs_at = defaultdict(list)  # (predictor epochs, head, hidden) -> runs
    for r in recs + hidden:
        if r.get("predictor_epochs"):
            runs_at[int(r["predictor_epochs"]), r["head"], bool(r.get("blank_buffer"))].append(r)
    final = lambda runs: mean_std([r["minADE"][-1] for r in runs])[0] if runs else None  # noqa: E731
    for epochs in sorted({e for e, h, blank in runs_at if blank}):
        base = final(runs_at[epochs, "none", False])
        cells = []
        for h in heads:
            kept, blank = runs_at[epochs, h, False], runs_at[epochs, h, True]
            v, b = final(kept), final(blank)
            share = f"{100 * (b - v) / (base - v):.0f} %" if None not in (v, b, base) and base > v else "-"
            cells += [f"{v:.3f}" if v is not None else "-", f"{b:.3f}" if b is not None else "-",
                      (difference_cell(kept, blank) or "-") if kept and blank else "-", share]  # fmt: skip
        lines.append("| " + " | ".join([str(epochs), f"{base:.3f}" if base is not None else "-", *cells]) + " |")
    return "\n".join(lines + ["", "Final-step val minADE of each head of the budget table as trained and with its error "
                              "buffer hidden at every step (`eval.blank_buffer=true`); the buffer adds: the paired "
                              "difference, as trained minus hidden; share of the gain: the part of the head's gain over "
                              "the rung's baseline that is lost with the buffer hidden (the rest is refinement of the "
                              "frozen predictor's output, no error feedback).", ""])  # fmt: skip


def buffer_runs(recs: list[dict], borrowed: list[dict]) -> tuple[list[dict], list[dict]]:
    """The buffer ablation's runs with, from the borrowed sweeps, the same heads at the B it lacks; and the baselines.
    Only the ablation's seeds: each row is paired with the baseline it was trained on."""
    seeds = {r.get("seed", 0) for r in recs}
    mine = [r for r in borrowed if r.get("seed", 0) in seeds and not r.get("memory")]
    sizes, ablated = {r["B"] for r in recs}, {r["head"] for r in recs}
    heads = recs + [r for r in mine if r["head"] in ablated and r["B"] not in sizes]
    return heads, [r for r in mine if is_baseline(r)]


def longer_buffer_note(heads: list[dict]) -> str:
    """Per head, what each buffer length adds to the next shorter one: paired over the validation scenarios, the same
    seeds (the paper's Table III reads the gains between lengths: most recent errors are most informative)."""
    lines = []
    for head in sorted({r["head"] for r in heads}, key=figures.head_rank):
        by_b = defaultdict(list)
        for r in heads:
            if r["head"] == head and not r.get("blank_buffer"):
                by_b[r["B"]].append(r)
        steps = [(a, b, difference_interval(by_b[b], by_b[a])) for a, b in zip(sorted(by_b), sorted(by_b)[1:])]
        if cells := [f"B={a} -> {b} {interval_text(iv)}" for a, b, iv in steps if iv is not None]:
            lines.append(f"\n{head_label(head)}, each buffer length against the next shorter one (paired, final-step "
                         f"minADE, m): {'; '.join(cells)}.")
    return "\n".join(lines)


def repeats_of(sweep: str, recs: list[dict], pool: list[dict]) -> str:
    """The same-agent test (tables/drivers.py) of a table's heads against their baseline, for its first seed."""
    heads = [r for r in recs if not is_baseline(r) and not r.get("physics") and not r.get("memory")]
    seed = min((r.get("seed", 0) for r in heads), default=0)
    base = [b for b in baseline_of(heads, pool) if b.get("seed", 0) == seed] if heads else []
    if not base:
        return ""
    title = f"Does the gain repeat for the same agent? Its next window against another agent's ({sweep}, seed {seed})"
    return repeats_table(title, base[0], {r["head"]: r for r in heads if r.get("seed", 0) == seed})


def same_predictor_note(recs: list[dict], others: list[dict], pool: list[dict]) -> str:
    """Whether each head's per-scenario gain repeats in ``others``' run of the same seed and head (trained with
    another head seed on the same frozen predictor), per seed."""
    notes = []
    for seed in sorted({r.get("seed", 0) for r in recs if not is_baseline(r)}):
        heads = {r["head"]: r for r in recs if r.get("seed", 0) == seed and not is_baseline(r) and not r.get("memory")}
        again = {r["head"]: r for r in others if r.get("seed", 0) == seed and r["head"] in heads and not r.get("memory")
                 and r["B"] == heads[r["head"]]["B"]}  # fmt: skip
        base = [b for b in baseline_of(list(heads.values()), pool) if b.get("seed", 0) == seed] if heads else []
        if base and again:
            notes.append(head_seed_agreement(base[0], heads, again, seed))
    return "".join(notes)


def against_note(recs: list[dict], others: list[dict], sweep: str) -> str:
    """Each head against the same head (same B, no memory) of ``sweep`` trained with the same seeds: the paired
    difference of their final-step minADE over the validation scenarios (e.g. one stage against two stages)."""
    notes = []
    for head in sorted({r["head"] for r in recs if not is_baseline(r) and not r.get("memory")}, key=figures.head_rank):
        runs = [r for r in recs if r["head"] == head and not r.get("memory")]
        same = [o for o in others if o["head"] == head and not o.get("memory") and o["B"] == runs[0]["B"]]
        seeds = {r.get("seed", 0) for r in runs} & {o.get("seed", 0) for o in same}
        if not seeds:
            continue
        runs, same = ([r for r in rs if r.get("seed", 0) in seeds] for rs in (runs, same))
        here, there = (mean_std([r["minADE"][-1] for r in rs])[0] for rs in (runs, same))
        cell = difference_cell(runs, same)
        notes.append(f"\n{head_label(head)} here against {head_label(head)} of `{sweep}` (training seeds "
                     f"{', '.join(map(str, sorted(seeds)))}): {here:.3f} against {there:.3f} m at the final step"
                     + (f"; paired difference, 95 % CI: {cell} m." if cell else "."))  # fmt: skip
    return "".join(notes)


def one_seed_of_each(refs: list[dict]) -> list[dict]:
    """A physics reference trains nothing, so each seed of it gives the same numbers: keep its lowest seed, once
    (a chain run for another seed evaluates it again). Seeds that disagree are all kept, to show as mean ± std."""
    by: dict[tuple, list[dict]] = defaultdict(list)
    for r in sorted(refs, key=lambda r: r.get("seed", 0)):
        by[(r["dataset"], figures.physics_label(r))].append(r)
    agree = {key: all(r["minADE"] == runs[0]["minADE"] for r in runs) for key, runs in by.items()}
    return [r for key, runs in by.items() for r in (runs[:1] if agree[key] else runs)]


def collect_tables(results_dir: Path, sweeps: dict | None = None, caption: str = "") -> Path:
    """Write ``tables.md`` and the figures into ``results_dir`` from its published runs; return the tables' path."""
    records = load_records(results_dir)
    if not records:
        raise FileNotFoundError(f"no */*/metrics.json under {results_dir}: run `python -m retrospect.tables stage=run` first")
    sweeps = sweeps or {}
    specs = {(s.get("into") or n): s for n, s in sweeps.items()}  # directory -> its (last) sweep spec
    physics_dirs = [d for d in records if specs.get(d, {}).get("table") == "physics"]
    for d in physics_dirs:
        records[d] = one_seed_of_each(records[d])
    physics = [r for d in physics_dirs for r in records[d]]
    for r in physics:
        r["physics"] = True
    for d, recs in records.items():  # the unit a sweep's intervals resample: each record carries its sweep's
        for r in recs:
            r["bootstrap"] = specs.get(d, {}).get("bootstrap", BY_SCENARIO)
    shown = results_dir.resolve()
    shown = shown.relative_to(Path.cwd()) if shown.is_relative_to(Path.cwd()) else shown  # the same on every clone
    parts = ["# Results", "", f"Collected from `{shown}` by `python -m retrospect.tables stage=collect`."
             + (f" {caption}" if caption else ""), ""]  # fmt: skip
    if stale := stale_records(results_dir):  # their rows compare runs of two lineages until they are made anew
        parts += [f"**Stale**: {', '.join(f'`{k}`' for k in stale)} read an earlier run of their source than the one "
                  "on record; `python -m retrospect.tables stage=run` makes them anew.", ""]
    order = [d for d in specs if d in records] + sorted(d for d in records if d not in specs)
    fig_dir = results_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    for d in order:
        spec = specs.get(d, {})
        kind, title = spec.get("table", "main"), spec.get("title", d)
        recs = records[d]
        borrowed = [r for src in _list(spec.get("baseline_from")) for r in records.get(src, [])]
        if kind == "physics":
            parts.append(main_table(title, recs, recs))
        elif kind == "curve":
            parts.append(curve_table(title, recs, _refs(physics, recs)))
            figures.plot_curves(recs, _refs(physics, recs), fig_dir / f"{d}_curve.png", title)
        elif kind == "budget":  # seed 0's ladder; runs with the buffer hidden (a diagnostic) beside the heads
            seed0 = [r for r in recs + borrowed if r.get("seed", 0) == min(x.get("seed", 0) for x in recs + borrowed)]
            shown, hidden = [r for r in seed0 if not r.get("blank_buffer")], [r for r in seed0 if r.get("blank_buffer")]
            if hidden:
                parts.append(hidden_budget_table(title, shown, _refs(physics, recs), hidden))
            else:
                parts.append(budget_table(title, shown, _refs(physics, recs)))
            figures.plot_budget(shown, _refs(physics, recs), fig_dir / f"{d}.png", title, hidden)
            if spec.get("drivers") is not None:
                path = results_dir / d / DRIVERS_FILE
                command = "python -m retrospect.data " + " ".join([*spec["drivers"], f"drivers={path}"])
                parts.append(drivers_table(f"What the gain follows: each validation target's hidden driver ({d}, seed 0)",
                                           shown, path, command))  # fmt: skip
        elif kind == "buffer":
            heads, base = buffer_runs(recs, borrowed)
            rows = _refs(physics, recs) + base + heads
            parts.append(main_table(title, rows, rows) + longer_buffer_note(heads))
            figures.plot_buffer(heads, base, _refs(physics, recs), fig_dir / f"{d}.png", title)
        else:
            refs = _refs(physics, recs)
            have = {r.get("seed", 0) for r in recs if is_baseline(r)}  # a seed's own baseline, where the sweep has it
            extra = [r for r in borrowed if is_baseline(r) and r.get("seed", 0) not in have
                     and not any(r is x for x in refs)]  # a physics baseline is a reference row already
            own = {r.get("seed", 0) for r in recs}  # the baseline row of the table's own seeds, where it has them
            shown = recs + ([r for r in extra if r.get("seed", 0) in own] or extra)
            reference = [r for src in _list(spec.get("reference")) for r in records.get(src, [])] or None
            parts.append(main_table(title, refs + shown, refs + shown + borrowed, reference))
            pool = refs + shown + borrowed
            figures.plot_steps(shown, refs, fig_dir / f"{d}_per_step.png", title, lambda runs: baseline_of(runs, pool))  # noqa: B023
            if spec.get("repeats"):
                parts.append(repeats_of(d, shown, pool))
            if spec.get("same_predictor"):
                parts[-1] += same_predictor_note(shown, records.get(spec["same_predictor"], []), pool)
            if spec.get("against"):
                parts[-1] += against_note(shown, records.get(spec["against"], []), spec["against"])
            parts[-1] = parts[-1].rstrip("\n") + "\n"  # a blank line after the notes, before the next table
    path = results_dir / "tables.md"
    path.write_text("\n".join(parts))
    return path


def _list(value) -> list:
    return [value] if isinstance(value, str) else list(value or [])


def _refs(physics: list[dict], recs: list[dict]) -> list[dict]:
    """The physics references of the records' data set."""
    data = {r["dataset"] for r in recs}
    return [p for p in physics if p["dataset"] in data]
