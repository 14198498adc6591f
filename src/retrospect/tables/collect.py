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
    lines = [f"### {title}", "", "| model | K | B | minADE (final step) | vs. baseline | minFDE | MR | minADE per step |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in recs:
        rel = ""
        if base and r is not base and base["minADE"]:
            rel = f"{100 * (r['minADE'][-1] / base['minADE'][-1] - 1):+.1f} %"
        lines.append(
            f"| {HEAD_LABEL.get(r['head'], r['head'])} | {r['K']} | {r['B']} | {r['minADE'][-1]:.3f} | {rel} | "
            f"{r['minFDE'][-1]:.3f} | {r['MR'][-1]:.3f} | {_fmt(r['minADE'])} |"
        )
    conv = recs[0].get("metric_conventions", {}) if recs else {}
    lines += ["", f"Data: `{recs[0]['dataset'] if recs else '?'}`, split `val`, agent dropout "
              f"{recs[0]['agent_dropout'] if recs else '?'}; metric conventions: {conv}.", ""]  # fmt: skip
    return "\n".join(lines)


def buffer_table(recs: list[dict]) -> str:
    heads = sorted({r["head"] for r in recs if r["head"] != "none"}, key=lambda h: HEAD_ORDER.get(h, 9))
    sizes = sorted({r["B"] for r in recs})
    lines = ["### Buffer length ablation: final-step minADE", "", "| model | " + " | ".join(f"B={b}" for b in sizes) + " |",
             "|---|" + "---|" * len(sizes)]  # fmt: skip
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


def collect_tables(out_dir: Path) -> Path:
    records = load_records(out_dir)
    if not records:
        raise FileNotFoundError(f"no */*/metrics.json under {out_dir}: run `python -m retrospect.tables stage=run` first")
    parts = ["# Results", ""]
    if "main" in records:
        parts.append(main_table(records["main"], "Closed-loop rollouts, embedded SUMO data (nuScenes-like)"))
        plot_steps(records["main"], out_dir / "main_per_step.png", "minADE per rollout step")
    if "ood" in records:
        parts.append(main_table(records["ood"], "Out-of-distribution: 10 % of non-target agents dropped"))
        plot_steps(records["ood"], out_dir / "ood_per_step.png", "OOD: minADE per rollout step")
    if "buffer" in records or "main" in records:
        recs = records.get("buffer", []) + [r for r in records.get("main", []) if r["head"] != "none"]
        parts.append(buffer_table(recs))
    if "argoverse" in records:
        parts.append(main_table(records["argoverse"], "Argoverse-like SUMO profile (10 Hz, R=5, K=6)"))
    path = out_dir / "tables.md"
    path.write_text("\n".join(parts))
    return path
