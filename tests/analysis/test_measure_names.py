"""Measures with any names (issue 19, item 4): Japanese, spaces, punctuation, case.

Figures get distinct files and draw CJK glyphs (a missing glyph warns, which the test run turns
into an error and the report into an omission), the SPSS files get valid distinct variable names
with the original as the label, and ``export`` never shows a traceback.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from study_app.cli.main import app

MEASURES = ["温かさ", "好感度", "my score (1-7)", "my score [1-7]", "Wärme", "wärme"]


def _lab_csv(tmp_path: Path) -> Path:
    rng = np.random.default_rng(3)
    lines = ["participant,rotation,slide," + ",".join(f'"{m}"' for m in MEASURES)]
    for p in range(1, 9):
        for rotation in ("off", "on"):
            for slide in ("off", "on"):
                scores = np.clip(np.round(rng.normal(4, 1.2, len(MEASURES)), 2), 1, 7)
                lines.append(f"P{p},{rotation},{slide}," + ",".join(f"{s:g}" for s in scores))
    path = tmp_path / "names.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_report_figures_are_distinct_and_drawn(tmp_path: Path) -> None:
    out = tmp_path / "report"
    result = CliRunner().invoke(
        app, ["analyze", "-i", str(_lab_csv(tmp_path)), "--report", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert "warning" not in result.stderr  # nothing omitted: every figure drew its glyphs
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert len(figures) == len(MEASURES) * 2 * 2  # means and Q-Q, PNG and SVG, one per measure
    assert json.loads((out / "results.json").read_text())["omitted"] == []
    markdown = (out / "report.md").read_text()
    for reference in re.findall(r"\]\((figures/[^)]+\.png)\)", markdown):
        assert (out / reference).is_file()
    assert len(re.findall(r"^### ", markdown, flags=re.MULTILINE)) >= len(MEASURES)


def test_spss_files_have_valid_distinct_names_labelled_with_the_originals(tmp_path: Path) -> None:
    pyreadstat = pytest.importorskip("pyreadstat")
    out = tmp_path / "export"
    result = CliRunner().invoke(app, ["export", "-i", str(_lab_csv(tmp_path)), "--out", str(out)])
    assert result.exit_code == 0, result.output
    for name in ("scores_wide.sav", "scores_by_condition.sav"):
        _, meta = pyreadstat.read_sav(str(out / name))
        names = meta.column_names
        assert all(re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,63}", n) for n in names), names
        assert len({n.lower() for n in names}) == len(names)
        labels = " | ".join(meta.column_labels)
        assert all(m in labels for m in MEASURES), labels
