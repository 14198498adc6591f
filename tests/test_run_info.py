"""A run names the commit of its code, also when it runs from a snapshot that ``git archive`` exported (no .git)."""

from __future__ import annotations

import subprocess
import tarfile

import pytest

from retrospect.config.schema import project_root
from retrospect.utils import run_info


def test_a_run_from_an_archived_snapshot_names_the_archived_commit(tmp_path, monkeypatch):
    root = project_root()
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True).stdout.strip()
    if not head:
        pytest.skip(f"{root} is not a git checkout: nothing to archive")
    assert run_info.git_sha() == head  # in the checkout: its HEAD
    archive = tmp_path / "snapshot.tar"
    subprocess.run(["git", "archive", "--worktree-attributes", "-o", str(archive), "HEAD",
                    str(run_info.ARCHIVED_REVISION.relative_to(root))], cwd=root, check=True)  # fmt: skip
    with tarfile.open(archive) as tar:
        tar.extractall(tmp_path / "snapshot", filter="data")
    monkeypatch.setattr(run_info, "project_root", lambda: str(tmp_path / "snapshot"))  # not a checkout
    monkeypatch.setattr(run_info, "ARCHIVED_REVISION", tmp_path / "snapshot" / run_info.ARCHIVED_REVISION.relative_to(root))
    assert run_info.git_sha() == head
    run_info.ARCHIVED_REVISION.write_text("$Format:%H$\n")  # the template itself (a copy that git did not export)
    assert run_info.git_sha() is None
