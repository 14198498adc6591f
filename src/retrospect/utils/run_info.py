"""What every run records about itself: git SHA, package versions, and the metrics.json results file."""

from __future__ import annotations

import json
import subprocess
from importlib import metadata
from pathlib import Path

from retrospect.config.schema import project_root

_PACKAGES = ("retrospect", "torch", "lightning", "hydra-core", "torchmetrics", "numpy", "eclipse-sumo")


#: Holds the commit in a tree exported by ``git archive`` (.gitattributes: export-subst); in a checkout, the template.
ARCHIVED_REVISION = Path(__file__).resolve().parents[1] / "archived_revision.txt"


def git_sha() -> str | None:
    """The commit of the code that runs: of the checkout, else the one ``git archive`` wrote into a snapshot."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=project_root(), capture_output=True, text=True,
                             timeout=5)  # fmt: skip
        if sha := out.stdout.strip():
            return sha
    except (OSError, subprocess.SubprocessError):
        pass
    archived = ARCHIVED_REVISION.read_text().strip() if ARCHIVED_REVISION.is_file() else ""
    return archived if archived and not archived.startswith("$Format") else None


def package_versions() -> dict[str, str]:
    versions = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    return versions


def write_summary(path: str | Path, summary: dict) -> Path:
    """A command's summary as pretty JSON at ``path``, also printed (stream.json, the submission summary)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(summary, indent=2)
    path.write_text(text)
    print(text)
    return path


def write_metrics_json(path: str | Path, results: dict) -> Path:
    """Write ``results`` plus provenance to ``path`` (pretty JSON) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {**results, "git_sha": git_sha(), "versions": package_versions()}
    path.write_text(json.dumps(payload, indent=2))
    return path


def write_per_scenario(path: str | Path, kept: dict | None) -> Path | None:
    """Each evaluated scenario's source id and minADE per rollout step (``per_scenario.npz``), for paired tests."""
    if not kept or not kept["minADE"]:
        return None
    import numpy as np
    import torch

    path = Path(path)
    np.savez_compressed(path, source_ids=np.asarray(kept["source_ids"]),
                        minADE=torch.cat(kept["minADE"]).numpy().astype(np.float32))  # fmt: skip
    return path
