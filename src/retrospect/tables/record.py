"""Whether a published record is current: each record names the run it read (``source.json``) with a fingerprint of
that run's numbers, so a record made from an earlier run of its source (one made anew, or made again with other
numbers, since) is stale: the plan makes it anew (``on_record``) and ``tables.md`` lists it (``stale_records``).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from retrospect.tables.plan import Job


def fingerprint(results_dir: Path, key: str) -> str | None:
    """What identifies the published run ``key``: a hash of its numbers (a run made anew under the same name differs)."""
    metrics = results_dir / key / "metrics.json"
    if not metrics.is_file():
        return None
    return hashlib.sha256(json.dumps(json.loads(metrics.read_text())["minADE"]).encode()).hexdigest()[:16]


def on_record(job: Job, results_dir: Path) -> bool:
    """Published, and made from the run of its source that is on record now: a record made from an earlier run of
    the same name (a baseline trained anew since) is stale. Records without ``source.json`` cannot tell: kept."""
    if not job.finished(results_dir):
        return False
    read = job.run_dir(results_dir) / "source.json"
    if not job.source or not read.is_file():
        return True
    return json.loads(read.read_text()).get("fingerprint") == fingerprint(results_dir, job.source)


def stale_records(results_dir: Path) -> list[str]:
    """The records under ``results_dir`` made from an earlier run of their source than the one on record now (a
    source made again with other numbers replaced its record): ``stage=run`` makes them anew."""
    stale = []
    for read in sorted(results_dir.glob("*/*/source.json")):
        stamp = json.loads(read.read_text())
        if stamp.get("fingerprint") != fingerprint(results_dir, stamp.get("run", "")):
            stale.append(str(read.parent.relative_to(results_dir)))
    return stale


def stamp_source(target: Path, results_dir: Path, source: str) -> None:
    """Write which run the record ``target`` read (``source.json``), if it read one that is on record."""
    if source and (stamp := fingerprint(results_dir, source)):
        (target / "source.json").write_text(json.dumps({"run": source, "fingerprint": stamp}) + "\n")
