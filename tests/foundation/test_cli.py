"""One command-line style: ``study-app: error: ...`` and exit 2 for bad input (never a box),
help wrapped at the terminal's width, ``--version``, a semicolon CSV read as such."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from study_app import __version__
from study_app.cli.main import main
from study_app.resources import SOURCE_DIR


def _cli(
    *args: str, columns: int = 80, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "COLUMNS": str(columns), "PYTHONPATH": str(SOURCE_DIR)}
    return subprocess.run(
        [sys.executable, "-m", "study_app.cli.main", *args],
        capture_output=True,
        text=True,
        env=env,
        cwd=cwd,
        timeout=120,
        check=False,
    )


def test_version(capsys) -> None:  # type: ignore[no-untyped-def]
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"study-app {__version__}"


def test_usage_errors_have_one_style_and_exit_2() -> None:
    for args in (["serve", "--bogus"], ["export"], ["nonsense"]):
        done = _cli(*args)
        assert done.returncode == 2, (args, done.stderr)
        assert done.stderr.startswith("study-app: error: "), done.stderr
        assert "╭" not in done.stderr and "│" not in done.stderr
        assert "--help" in done.stderr


def test_help_is_wrapped_by_the_terminal() -> None:
    wide = _cli("serve", "--help", columns=160).stdout
    narrow = _cli("serve", "--help", columns=80).stdout
    assert max(len(line) for line in wide.splitlines()) > 100
    assert max(len(line) for line in narrow.splitlines()) <= 80
    assert "╭" not in wide


def test_a_semicolon_csv_is_read_with_its_separator(tmp_path: Path) -> None:
    rows = ["participant;rotation;slide;warmth;likeability"]
    for p in range(1, 5):
        for rotation in ("off", "on"):
            for slide in ("off", "on"):
                rows.append(f"P{p};{rotation};{slide};{3 + p % 3};{4 + (p + 1) % 2}")
    path = tmp_path / "scores.csv"
    path.write_text("\n".join(rows) + "\n")
    done = _cli("analyze", "--input", str(path), "--json")
    assert done.returncode == 0, done.stderr
    assert "warmth" in done.stdout
