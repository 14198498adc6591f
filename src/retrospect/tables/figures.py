"""PNG figures of the tables: minADE per rollout step (paper Fig. 1 / Fig. 4), the buffer-length ablation (Fig. 5),
the gain against the training budget, and a baseline's validation curve; physics references in grey, each in its
own dash pattern.

Built without pyplot (an Agg canvas per figure), so they are safe anywhere.
"""

from __future__ import annotations

import textwrap
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from retrospect.heads import head_label

#: The order of the heads in tables and legends: the baseline, Ret-S, Ret-C, then any other head.
HEAD_ORDER = {"none": 0, "ret_s": 1, "ret_c": 2}


def head_rank(head: str) -> int:
    """A head's place in ``HEAD_ORDER`` (a head it does not list comes after those it does)."""
    return HEAD_ORDER.get(head, len(HEAD_ORDER))


def color(head: str) -> str:
    """A head's colour, the same in every panel and figure (matplotlib's cycle by the head's rank)."""
    return f"C{head_rank(head)}"


def label(head: str) -> str:
    """A head's legend entry: its ``CONFIG.LABEL`` (retrospect.heads), else its name."""
    return "baseline" if head == "none" else head_label(head)


def _figure(ncols: int = 1) -> tuple[Figure, list]:
    fig = Figure(figsize=(5 * ncols, 3.6))
    FigureCanvasAgg(fig)
    return fig, [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]


def _save(fig: Figure, axes: list, path: Path, title: str, legend_at: str = "best") -> None:
    for ax in axes:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc=legend_at)
    fig.suptitle("\n".join(textwrap.wrap(title, 75 * len(axes))[:2]), fontsize=9)  # two lines fit the figure
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _mean(runs: list[dict], key: str = "minADE") -> list[float]:
    return pd.DataFrame([r[key] for r in runs]).mean().tolist()


def physics_label(r: dict) -> str:
    """A physics reference by its model config (``model=physics_fan`` in its run name), else its class."""
    parts = dict(p.partition("=")[::2] for p in Path(r["run_dir"]).name.split(","))
    return f"{parts.get('model', r.get('model', 'physics'))} (K={r['K']})"


def physics_style(r: dict, i: int) -> dict:
    """The i-th physics reference's line: grey, each in its own dash pattern so the legend tells them apart."""
    dashes = ("--", ":", "-.", (0, (6, 2, 1, 2, 1, 2)))  # four references on real nuScenes
    return {"ls": dashes[i % len(dashes)], "color": "0.5", "label": physics_label(r)}


def plot_steps(recs: list[dict], physics: list[dict], path: Path, title: str,
               baseline_of: Callable[[list[dict]], list[dict]] | None = None) -> None:  # fmt: skip
    """Left: minADE per rollout step of each model (mean over seeds), physics references in grey. Right, where
    ``baseline_of`` finds a model's baseline runs: its minADE per step over theirs (the tables' last column), which
    the left panel's scale hides once the models are far below the physics references."""
    by: dict[tuple, list[dict]] = defaultdict(list)
    for r in recs:
        by[(r["head"], r["B"], r.get("model"), r.get("memory", 0))].append(r)
    groups = sorted(by.items(), key=lambda kv: (head_rank(kv[0][0]), kv[0][3]))
    ratios = {}
    for key, runs in groups:
        base = baseline_of(runs) if baseline_of else []
        if base and not any(r is b for r in runs for b in base):
            ratios[key] = [a / b for a, b in zip(_mean(runs), _mean(base))]
    fig, axes = _figure(2 if ratios else 1)
    ax = axes[0]
    for (head, _b, model, memory), runs in groups:
        steps = _mean(runs)
        name = label(head) + (f" + memory (M={memory})" if memory else "")
        ax.plot(range(1, len(steps) + 1), steps, marker="o", label=f"{name} ({model}, n={len(runs)})")
        if (head, _b, model, memory) in ratios:
            ratio = ratios[(head, _b, model, memory)]
            axes[1].plot(range(1, len(ratio) + 1), ratio, marker="o", color=ax.lines[-1].get_color(), label=name)
    for i, r in enumerate(physics):
        ax.plot(range(1, len(r["minADE"]) + 1), r["minADE"], **physics_style(r, i))
    ax.set_xlabel("rollout step")
    ax.set_ylabel("minADE (m)")
    if ratios:
        axes[1].axhline(1.0, color="k", ls=":", label="its baseline")
        axes[1].set_xlabel("rollout step")
        axes[1].set_ylabel("minADE / its baseline's")
    _save(fig, axes, path, title)


def read_curve(rec: dict) -> pd.DataFrame | None:
    path = Path(rec["run_dir"]) / "curve.csv"
    return pd.read_csv(path) if path.is_file() else None


def plot_curves(recs: list[dict], physics: list[dict], path: Path, title: str) -> None:
    """Validation minADE (final step) by epoch of each seed, with the learning rate on a second axis."""
    fig, (ax,) = _figure()
    lr_ax = ax.twinx()
    for r in sorted(recs, key=lambda r: r.get("seed", 0)):
        curve = read_curve(r)
        if curve is not None:
            ax.plot(curve["epoch"] + 1, curve["val/minADE"], marker="o", label=f"seed {r.get('seed')}")
            if "lr" in curve:  # each epoch's learning rate, thin and in the seed's colour
                lr_ax.step(curve["epoch"] + 1, curve["lr"], where="mid", lw=0.8, alpha=0.5,
                           color=ax.lines[-1].get_color())  # fmt: skip
    for i, r in enumerate(physics):
        ax.axhline(r["minADE"][-1], **physics_style(r, i))
    lr_ax.set_yscale("log")
    lr_ax.set_ylabel("learning rate (thin)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("epoch")
    ax.set_ylabel("val minADE, final step (m)")
    _save(fig, [ax], path, title)


def budget_rows(recs: list[dict]) -> dict[int, dict[str, float]]:
    """predictor epochs -> head -> final-step minADE (mean over runs)."""
    rows: dict[int, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in recs:
        if r.get("predictor_epochs"):
            rows[int(r["predictor_epochs"])][r["head"]].append(r["minADE"][-1])
    return {e: {h: sum(v) / len(v) for h, v in row.items()} for e, row in sorted(rows.items())}


def plot_budget(recs: list[dict], physics: list[dict], path: Path, title: str, hidden: list[dict] = ()) -> None:
    """Left: final-step minADE against the predictor's epochs; right: each head's gain against the baseline's minADE.
    ``hidden``: the heads' runs with the buffer hidden, dashed in the head's colour."""
    rows, blank_rows = budget_rows(recs), budget_rows(list(hidden))
    fig, (left, right) = _figure(2)
    heads = sorted({h for row in rows.values() for h in row}, key=head_rank)
    for h in heads:
        for table, style, suffix in ((rows, "-", ""), (blank_rows, "--", " (buffer hidden)")):
            pts = [(e, row[h]) for e, row in table.items() if h in row]
            if not pts:
                continue
            left.plot(*zip(*pts), marker="o", linestyle=style, color=color(h), label=label(h) + suffix)
            gain = [(rows[e]["none"], 100 * (1 - row[h] / rows[e]["none"])) for e, row in table.items()
                    if h != "none" and h in row and "none" in rows.get(e, {})]  # fmt: skip
            if gain:
                right.plot(*zip(*gain), marker="o", linestyle=style, color=color(h), label=label(h) + suffix)
    for i, r in enumerate(physics):
        left.axhline(r["minADE"][-1], **physics_style(r, i))
    left.set_xscale("log", base=2)
    left.set_xlabel("baseline training epochs")
    left.set_ylabel("val minADE, final step (m)")
    right.set_xlabel("baseline minADE (m)")
    right.set_ylabel("gain over the baseline (%)")
    right.invert_xaxis()
    _save(fig, [left, right], path, title)


def plot_buffer(recs: list[dict], baselines: list[dict], physics: list[dict], path: Path, title: str) -> None:
    """Final-step minADE against the buffer length B for each head, the baseline and the physics references as lines
    (a reference far above the rest only in the legend, with its value: drawn, it would flatten the differences)."""
    fig, (ax,) = _figure()
    for h in sorted({r["head"] for r in recs if r["head"] != "none"}, key=head_rank):
        by_b: dict[int, list[float]] = defaultdict(list)
        for r in recs:
            if r["head"] == h:
                by_b[r["B"]].append(r["minADE"][-1])
        bs = sorted(by_b)
        ax.plot(bs, [sum(by_b[b]) / len(by_b[b]) for b in bs], marker="o", color=color(h), label=label(h))
    if baselines:
        ax.axhline(sum(r["minADE"][-1] for r in baselines) / len(baselines), color="k", ls=":", label="baseline")
    low, high = ax.get_ylim()
    for i, r in enumerate(physics):
        style, value = physics_style(r, i), r["minADE"][-1]
        if value <= high + (high - low):  # near enough to draw without flattening the rest
            ax.axhline(value, **style)
        else:
            ax.plot([], [], **{**style, "label": f"{style['label']}: {value:.3f} (off the scale)"})
    ax.set_xlabel("buffer length B")
    ax.set_ylabel("val minADE, final step (m)")
    low, high = ax.get_ylim()
    ax.set_ylim(low, high + 0.7 * (high - low))  # room above every line for the legend
    _save(fig, [ax], path, title, legend_at="upper right")
