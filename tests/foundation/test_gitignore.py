"""What a study day leaves in the work tree stays out of git: one `git add -A` must not commit
participant data or the key that signs the logins and backups."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from study_app.settings import PROJECT_DIR

LEFT_BY_A_DAY = [
    "study.db",
    "study.db-wal",
    "study.db.secret_key",
    "study.db.lock",
    "backups/2026-12-15/study.sqlite",
    "backups/2026-12-15/manifest.json",
    "backup-20261215-101500/study.sqlite",
    "exports/scores_long.csv",
    "rehearsal/study.db",
]


def test_a_study_days_files_are_ignored(tmp_path: Path) -> None:
    git = shutil.which("git")
    if git is None or not (PROJECT_DIR / ".gitignore").exists():
        pytest.skip("no git or no checkout")
    repo = tmp_path / "repo"
    repo.mkdir()
    shutil.copy(PROJECT_DIR / ".gitignore", repo / ".gitignore")
    subprocess.run([git, "init", "-q"], cwd=repo, check=True)
    for name in LEFT_BY_A_DAY:
        (repo / name).parent.mkdir(parents=True, exist_ok=True)
        (repo / name).write_text("data")
    (repo / "notes.md").write_text("a file that is meant to be committed")
    status = subprocess.run(
        [git, "status", "--porcelain", "--untracked-files=all"],
        cwd=repo,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    assert sorted(line[3:] for line in status.splitlines()) == [".gitignore", "notes.md"]
