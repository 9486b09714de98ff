"""Shared fixtures of the analysis tests: the committed CSV fixtures and small datasets."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis.dataset import StudyDataset

FIXTURES = Path(__file__).resolve().parent / "fixtures"
PAPER_PROTOCOL = Path(__file__).resolve().parents[2] / "protocols" / "senft2020.toml"


def paper_predictions() -> tuple[object, ...]:
    """The paper's P1-P4, read from its protocol (the only place predictions live)."""
    from study_app.protocol import load_protocol

    return tuple(load_protocol(PAPER_PROTOCOL).protocol.predictions)


@pytest.fixture
def paper_like() -> StudyDataset:
    """N = 23, warmth and likeability; built to give the paper's F values (make_fixtures.py);
    with the predictions of the paper's protocol, as the database loader would attach them."""
    dataset = StudyDataset.from_csv(FIXTURES / "paper_like.csv")
    return dataclasses.replace(dataset, predictions=paper_predictions())


@pytest.fixture
def paper_like_with_items(paper_like: StudyDataset) -> StudyDataset:
    """paper_like plus its item-level answers and item texts, as the database would give."""
    raw = pd.read_csv(FIXTURES / "paper_like_items.csv")
    order = {("off", "off"): 1, ("off", "on"): 2, ("on", "off"): 3, ("on", "on"): 4}
    items = pd.DataFrame(
        {
            "participant": raw["participant"],
            "session_position": [
                order[(r, s)] for r, s in zip(raw["rotation"], raw["slide"], strict=True)
            ],
            "condition": [
                f"rotation {r}, slide {s}"
                for r, s in zip(raw["rotation"], raw["slide"], strict=True)
            ],
            "instrument": raw["measure"].map({"warmth": "rosas", "likeability": "godspeed"}),
            "subscale": raw["measure"],
            "item_id": raw["item_id"],
            "value": raw["value"],
            "reverse_keyed": False,
            "answered_at": "2020-03-23T10:00:00+00:00",
        }
    )
    texts = items.drop_duplicates(["instrument", "item_id"])[
        ["instrument", "subscale", "item_id"]
    ].assign(text=lambda t: "item " + t["item_id"], reverse_keyed=False)
    return StudyDataset(
        scores=paper_like.scores,
        factors=paper_like.factors,
        protocol_hash=paper_like.protocol_hash,
        protocol_name="paper-like fixture",
        items=items,
        item_texts=texts.reset_index(drop=True),
        excluded=pd.DataFrame({"participant": ["P24", "P25"], "reason": ["sensor issue"] * 2}),
        measure_labels={"warmth": "Warmth (RoSAS)", "likeability": "Likeability (Godspeed)"},
        source="fixture",
        predictions=paper_like.predictions,
    )


def random_long(
    rng: np.random.Generator, *, n: int = 12, levels_a: int = 2, levels_b: int = 2
) -> pd.DataFrame:
    """A long table of random scores with participant effects, for cross-checks."""
    rows = []
    for i in range(n):
        person = rng.normal(0, 1)
        for a in range(levels_a):
            for b in range(levels_b):
                rows.append(
                    {
                        "participant": f"p{i}",
                        "a": f"a{a}",
                        "b": f"b{b}",
                        "y": person + 0.4 * a - 0.3 * b + rng.normal(0, 1 + 0.5 * a * b),
                    }
                )
    return pd.DataFrame(rows)


def assert_every_section_has_content(markdown: str) -> None:
    """No heading stands alone (the next thing after it is text, a table or a deeper heading)
    and no table is a header without rows: what a reader of report.md would take for a bug."""
    lines = [line for line in markdown.splitlines() if line.strip()]
    for index, line in enumerate(lines):
        if line.startswith("#"):
            level = len(line) - len(line.lstrip("#"))
            following = lines[index + 1] if index + 1 < len(lines) else ""
            deeper = following.startswith("#" * (level + 1))
            assert following and (deeper or not following.startswith("#")), (
                f"heading {line!r} has nothing under it"
            )
        if line.startswith("|---") or line.startswith("|---|"):
            following = lines[index + 1] if index + 1 < len(lines) else ""
            assert following.startswith("| "), f"table {lines[index - 1]!r} has no rows"
