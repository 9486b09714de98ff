"""The report cache: keyed by the data's content, so a change is never served stale."""

from __future__ import annotations

import dataclasses
import threading
import time

import pandas as pd
import pytest

from analysis.dataset import StudyDataset
from analysis.report_cache import (
    REPORT_FRAGMENTS,
    ReportCache,
    cached_report_html_fragment,
    dataset_fingerprint,
)

from .conftest import FIXTURES


def test_equal_content_has_one_fingerprint_and_any_change_another(
    paper_like_with_items: StudyDataset,
) -> None:
    dataset = paper_like_with_items
    key = dataset_fingerprint(dataset, ci="ordinary")
    # Loaded again from the files: other objects, the same content.
    fresh = dataclasses.replace(
        dataset, scores=StudyDataset.from_csv(FIXTURES / "paper_like.csv").scores
    )
    assert dataset_fingerprint(fresh, ci="ordinary") == key

    items = dataset.items.copy()
    items.loc[17, "value"] = int(items.loc[17, "value"]) % 7 + 1  # one answer
    scores = dataset.scores.copy()
    scores.loc[3, "score"] = scores.loc[3, "score"] + 1 / 6
    excluded = pd.concat(
        [dataset.excluded, pd.DataFrame({"participant": ["P07"], "reason": ["asleep"]})],
        ignore_index=True,
    )
    prediction = {"id": "P1", "dv": "warmth", "effect": "rotation", "direction": "on > off"}
    changes = {
        "answer": dataclasses.replace(dataset, items=items),
        "score": dataclasses.replace(dataset, scores=scores),
        "exclusion": dataclasses.replace(dataset, excluded=excluded),
        "protocol": dataclasses.replace(dataset, protocol_hash="sha256:other"),
        "predictions": dataclasses.replace(dataset, predictions=(prediction,)),
        "correction": dataclasses.replace(dataset, correction="bonferroni"),
        "labels": dataclasses.replace(dataset, measure_labels={"warmth": "Warmth"}),
    }
    keys = {name: dataset_fingerprint(changed, ci="ordinary") for name, changed in changes.items()}
    assert key not in keys.values()
    assert len(set(keys.values())) == len(keys)
    assert dataset_fingerprint(dataset, ci="within") != key  # the options are part of it


def test_objects_as_predictions_are_fingerprinted_by_their_fields(
    paper_like: StudyDataset,
) -> None:
    class Spec:  # like the protocol's prediction objects: no value-based repr
        def __init__(self, direction: str) -> None:
            self.id, self.dv, self.effect, self.direction = "P1", "warmth", "rotation", direction

    same = [dataclasses.replace(paper_like, predictions=(Spec("on > off"),)) for _ in range(2)]
    other = dataclasses.replace(paper_like, predictions=(Spec("off > on"),))
    assert dataset_fingerprint(same[0]) == dataset_fingerprint(same[1])
    assert dataset_fingerprint(other) != dataset_fingerprint(same[0])


def test_the_cache_builds_once_per_key_and_keeps_the_last_few() -> None:
    cache = ReportCache(max_entries=2)
    builds: list[str] = []

    def build(value: str) -> str:
        builds.append(value)
        return value.upper()

    assert cache.get_or_build("a", lambda: build("a")) == "A"
    assert cache.get_or_build("a", lambda: build("again")) == "A"
    assert cache.info() == (1, 1, 1)
    cache.get_or_build("b", lambda: build("b"))
    cache.get_or_build("a", lambda: build("a2"))  # a is the most recent now
    cache.get_or_build("c", lambda: build("c"))  # evicts b
    assert cache.get_or_build("b", lambda: build("b2")) == "B2"
    assert builds == ["a", "b", "c", "b2"]
    with pytest.raises(ValueError, match="at least 1"):
        ReportCache(max_entries=0)


def test_a_failed_build_is_not_cached() -> None:
    cache = ReportCache()

    def fail() -> str:
        raise ValueError("too few participants")

    with pytest.raises(ValueError, match="too few"):
        cache.get_or_build("k", fail)
    assert cache.get_or_build("k", lambda: "built") == "built"


def test_requests_for_the_same_content_at_once_build_it_once() -> None:
    cache = ReportCache()
    builds = []

    def slow_build() -> str:
        builds.append(1)
        time.sleep(0.2)
        return "report"

    results: list[str] = []
    threads = [
        threading.Thread(target=lambda: results.append(cache.get_or_build("k", slow_build)))
        for _ in range(4)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert results == ["report"] * 4 and len(builds) == 1
    assert cache.info().hits == 3


def test_the_cached_fragment_is_the_report_of_that_content() -> None:
    dataset = StudyDataset.from_csv(FIXTURES / "small_random.csv")
    before = REPORT_FRAGMENTS.info()
    first = cached_report_html_fragment(dataset, robustness=False)
    second = cached_report_html_fragment(
        StudyDataset.from_csv(FIXTURES / "small_random.csv"), robustness=False
    )
    after = REPORT_FRAGMENTS.info()
    assert second == first and "comfort" in first
    assert (after.misses - before.misses, after.hits - before.hits) == (1, 1)
    scores = dataset.scores.copy()
    scores.loc[0, "score"] += 5.0
    changed = cached_report_html_fragment(
        dataclasses.replace(dataset, scores=scores), robustness=False
    )
    assert changed != first and REPORT_FRAGMENTS.info().misses == after.misses + 1
