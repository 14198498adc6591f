"""The run's CSV log (``csv/metrics.csv``) across resumes.

Lightning's CSVLogger deletes an existing ``metrics.csv`` when it starts, so a resumed run would lose the
validation curve of the epochs before the interruption. ``keep_before_resume`` moves it aside first (``metrics.<n>.csv``,
numbered in order); ``read_csv_log`` reads them all back as one table.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from lightning.fabric.utilities.rank_zero import rank_zero_only

#: Where the CSV logger of ``conf/logger/csv.yaml`` writes, relative to the run directory.
CSV_LOG = Path("csv") / "metrics.csv"


def _parts(run_dir: Path) -> list[Path]:
    parts = sorted((run_dir / CSV_LOG.parent).glob("metrics.*.csv"), key=lambda p: int(p.suffixes[0][1:]))
    return parts + [p for p in [run_dir / CSV_LOG] if p.is_file()]


@rank_zero_only  # every DDP rank runs the command; one moves the file
def keep_before_resume(run_dir: Path) -> Path | None:
    """Move the run's ``metrics.csv`` to the next free ``metrics.<n>.csv`` before a resumed run's logger deletes it."""
    current = Path(run_dir) / CSV_LOG
    if not current.is_file():
        return None
    kept = current.with_name(f"metrics.{len(_parts(Path(run_dir))) - 1}.csv")
    current.rename(kept)
    return kept


def read_csv_log(run_dir: Path) -> pd.DataFrame | None:
    """Every row the run logged, over all its resumed parts, in order (None without a CSV log)."""
    parts = _parts(Path(run_dir))
    if not parts:
        return None
    return pd.concat([pd.read_csv(p) for p in parts], ignore_index=True)
