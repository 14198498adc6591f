"""``python -m retrospect.tables.compare BASELINE RUN [RUN ...]``: each run's final-step minADE against a baseline
run's, with the paired bootstrap 95 % interval of the difference over the same validation scenarios.

For comparisons outside a table (a diagnostic on one checkpoint: its neighbours hidden, its buffer hidden, ...):
the arguments are run directories of ``retrospect.eval`` or ``retrospect.train`` (their ``metrics.json`` and
``per_scenario.npz``), the first the baseline. The statistics are those of the tables (tables/stats.py).
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

from retrospect.cli_errors import one_line
from retrospect.errors import RetrospectError
from retrospect.tables.collect import missed_text
from retrospect.tables.stats import Interval, bootstrap_interval, interval_text, paired_differences


class CompareError(RetrospectError, FileNotFoundError):
    """A run directory given to compare lacks the files a paired comparison reads."""


@dataclass
class Comparison:
    run: Path
    minade: float  # final-step minADE (m)
    relative: float  # minade / the baseline's - 1
    difference: Interval  # run - baseline, paired over the scenarios (m)
    agents_missed: dict | None  # what an OOD evaluation hid, as recorded


def final_minade(run_dir: Path) -> tuple[float, dict]:
    """A run's final-step minADE and its whole metrics.json."""
    path = run_dir / "metrics.json"
    if not path.is_file():
        raise CompareError(f"{path} not found: give run directories of retrospect.eval or retrospect.train that finished")
    metrics = json.loads(path.read_text())
    return float(metrics["minADE"][-1]), metrics


def compare(baseline: Path, runs: list[Path]) -> tuple[float, list[Comparison]]:
    """The baseline's final-step minADE and each of ``runs`` against it, scenario by scenario (they must have been
    evaluated on the same ones)."""
    base, _ = final_minade(baseline)
    rows = []
    for run in runs:
        value, metrics = final_minade(run)
        diff = paired_differences([(run, baseline)])
        if diff is None:
            raise CompareError(f"{run} or {baseline} has no per_scenario.npz: evaluate it again with retrospect.eval")
        rows.append(Comparison(run, value, value / base - 1, bootstrap_interval(diff), metrics.get("agents_missed")))
    return base, rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m retrospect.tables.compare", description=__doc__.split("\n\n")[0])
    parser.add_argument("baseline", type=Path, help="the run every other is compared with")
    parser.add_argument("runs", type=Path, nargs="+", help="the runs to compare with it")
    args = parser.parse_args(argv)
    try:
        base, rows = compare(args.baseline, args.runs)
    except RetrospectError as err:  # bad input: one line, as every command prints it (cli_errors)
        print(one_line(err), file=sys.stderr)
        return 1
    print(f"{args.baseline}: final-step minADE {base:.3f} m (baseline)")
    for row in rows:
        missed = f"; {missed_text(row.agents_missed)}" if row.agents_missed else ""
        print(f"{row.run}: {row.minade:.3f} m ({100 * row.relative:+.1f} %), difference (m), 95 % CI: "
              f"{interval_text(row.difference)}{missed}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
