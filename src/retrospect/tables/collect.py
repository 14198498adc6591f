"""Turn the ``metrics.json`` files of the table sweeps into Markdown tables and a per-step figure."""

from __future__ import annotations

import json
from pathlib import Path

HEAD_ORDER = {"none": 0, "ret_s": 1, "ret_c": 2}
HEAD_LABEL = {"none": "closed-loop baseline (no retrospection)", "ret_s": "Ret-S", "ret_c": "Ret-C"}


def load_records(out_dir: Path) -> dict[str, list[dict]]:
    """experiment name -> its run records (metrics.json contents, with the run dir added)."""
    records: dict[str, list[dict]] = {}
    for path in sorted(out_dir.glob("*/*/metrics.json")):
        rec = json.loads(path.read_text())
        rec["run_dir"] = str(path.parent)
        records.setdefault(path.parent.parent.name, []).append(rec)
    return records


def _fmt(values: list[float] | None) -> str:
    return " / ".join(f"{v:.3f}" for v in values) if values else "-"


def main_table(recs: list[dict], title: str) -> str:
    recs = sorted(recs, key=lambda r: (HEAD_ORDER.get(r["head"], 9), r["B"]))
    base = next((r for r in recs if r["head"] == "none"), None)
    lines = [f"### {title}", "", "| model | K | B | minADE (final step) | vs. baseline | minFDE | MR | minADE per step | "
             "per step / baseline |", "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in recs:
        rel, ratios = "", ""
        if base and r is not base and base["minADE"]:
            rel = f"{100 * (r['minADE'][-1] / base['minADE'][-1] - 1):+.1f} %"
            ratios = " / ".join(f"{a / b:.2f}" for a, b in zip(r["minADE"], base["minADE"]))
        lines.append(
            f"| {HEAD_LABEL.get(r['head'], r['head'])} | {r['K']} | {r['B']} | {r['minADE'][-1]:.3f} | {rel} | "
            f"{r['minFDE'][-1]:.3f} | {r['MR'][-1]:.3f} | {_fmt(r['minADE'])} | {ratios} |"
        )
    conv = recs[0].get("metric_conventions", {}) if recs else {}
    dropout = f"{recs[0]['agent_dropout']} ({recs[0].get('agent_dropout_select', 'random')})" if recs else "?"
    lines += ["", f"Data: `{recs[0]['dataset'] if recs else '?'}`, split `val`, agent dropout {dropout}; "
              f"metric conventions: {conv}.", ""]  # fmt: skip
    return "\n".join(lines)


def buffer_table(recs: list[dict]) -> str:
    heads = sorted({r["head"] for r in recs if r["head"] != "none"}, key=lambda h: HEAD_ORDER.get(h, 9))
    sizes = sorted({r["B"] for r in recs})
    model = recs[0].get("model", "") if recs else ""
    header = "| model | " + " | ".join(f"B={b}" for b in sizes) + " |"
    lines = [f"### Buffer length ablation ({model}): final-step minADE", "", header, "|---|" + "---|" * len(sizes)]
    for h in heads:
        row = {r["B"]: r["minADE"][-1] for r in recs if r["head"] == h}
        lines.append(f"| {HEAD_LABEL[h]} | " + " | ".join(f"{row[b]:.3f}" if b in row else "-" for b in sizes) + " |")
    return "\n".join(lines + [""])


def plot_steps(recs: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for r in sorted(recs, key=lambda r: HEAD_ORDER.get(r["head"], 9)):
        ax.plot(range(1, len(r["minADE"]) + 1), r["minADE"], marker="o", label=HEAD_LABEL.get(r["head"], r["head"]))
    ax.set_xlabel("rollout step")
    ax.set_ylabel(f"minADE$_{{{recs[0]['K']}}}$ (m)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


#: The order of the tables in tables.md (others follow by name).
ORDER = ["main", "buffer", "blank", "ood", "ood_nearest", "ood_all", "joint", "blank_joint", "control", "blank_control",
         "main_gru", "buffer_gru", "blank_gru", "ood_gru", "ood_nearest_gru", "interaction", "interaction_eval"]  # fmt: skip

#: Tables without a baseline run of their own compare with the ``none`` run of this directory.
BASELINE_FROM = {"joint": "main", "control": "main", "blank_joint": "blank", "blank_control": "blank"}

TITLES = {
    "main": "Closed-loop rollouts on the embedded SUMO data (nuScenes-like: 2 Hz, R=7), LAformer: baseline, then "
    "each head trained on its frozen predictor",
    "joint": "One-stage training: LAformer and head trained together from scratch (experiment=sumo_main)",
    "blank_joint": "Diagnostic: the one-stage checkpoints with the error buffer hidden at every step",
    "ood_nearest": "Out-of-distribution: the 10 % of the non-target agents closest to the target dropped in every "
    "step, LAformer",
    "ood_all": "Out-of-distribution, extreme: every non-target agent dropped in every step, LAformer",
    "ood_nearest_gru": "Out-of-distribution: the 10 % closest non-target agents dropped in every step, GRU predictor",
    "main_gru": "Closed-loop rollouts on the embedded SUMO data, GRU predictor",
    "ood": "Out-of-distribution: 10 % of the non-target agents dropped in every step, LAformer",
    "ood_gru": "Out-of-distribution: 10 % of the non-target agents dropped in every step, GRU predictor",
    "blank": "Diagnostic: the main LAformer checkpoints with the error buffer hidden at every step",
    "blank_gru": "Diagnostic: the same GRU checkpoints with the error buffer hidden at every step",
    "interaction": "INTERACTION (real drone recordings, 10 Hz, R=7 steps 0.5 s apart), LAformer",
    "control": "Control: one-stage Ret-C whose loss does not reach the predictor (system.head_trains_predictor=false)",
    "blank_control": "Diagnostic: the control checkpoint with the error buffer hidden at every step",
    "interaction_eval": "INTERACTION (real drone recordings, 10 Hz, R=7 steps 0.5 s apart), LAformer, K=6",
    "argoverse": "Argoverse-like SUMO profile (10 Hz, R=5, K=6), LAformer Argoverse preset",
}


def collect_tables(out_dir: Path) -> Path:
    records = load_records(out_dir)
    if not records:
        raise FileNotFoundError(f"no */*/metrics.json under {out_dir}: run `python -m retrospect.tables stage=run` first")
    parts = ["# Results", "", f"Collected from `{out_dir}` by `python -m retrospect.tables stage=collect`.", ""]
    for name in sorted(records, key=lambda n: (ORDER.index(n) if n in ORDER else len(ORDER), n)):
        recs = records[name]
        if name.startswith("buffer"):
            main = records.get("main" + name[len("buffer"):], [])
            parts.append(buffer_table(recs + [r for r in main if r["head"] != "none" and r["B"] not in {x["B"] for x in recs}]))
            continue
        title = TITLES.get(name, name)
        if not any(r["head"] == "none" for r in recs) and name in BASELINE_FROM:
            recs = recs + [r for r in records.get(BASELINE_FROM[name], []) if r["head"] == "none"]
        parts.append(main_table(recs, title))
        plot_steps(recs, out_dir / f"{name}_per_step.png", title.split(",")[0][:60])
    path = out_dir / "tables.md"
    path.write_text("\n".join(parts))
    return path
