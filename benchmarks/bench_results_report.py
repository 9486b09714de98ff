"""Benchmark: the Results page's report, computed and then served from the content cache.

    .venv/bin/python benchmarks/bench_results_report.py [--repeats 3] [--json]

Uses the paper-like fixture with its item answers (N = 23, warmth and likeability, 1,012
answers: what the dashboard's report of a finished study analyses, mixed models included).
Times, in one process: the first report (imports of statsmodels, pingouin and matplotlib
included), a report of new content (one answer changed: the cache misses, so every analysis
runs again), a second view of unchanged content (the cache hits: the fingerprint of the data
only) and the fingerprint alone. Wall-clock medians over ``--repeats``; the machine is shared,
so the load average is printed too.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)

    from analysis.dataset import StudyDataset
    from analysis.report_cache import (
        REPORT_FRAGMENTS,
        cached_report_html_fragment,
        dataset_fingerprint,
    )
    from tests.analysis.conftest import FIXTURES, paper_like_with_items

    base = StudyDataset.from_csv(FIXTURES / "paper_like.csv")
    dataset = paper_like_with_items.__wrapped__(base)  # the fixture's body, not the fixture

    def changed(step: int) -> StudyDataset:
        items = dataset.items.copy()
        row = step % len(items)
        items.loc[row, "value"] = int(items.loc[row, "value"]) % 7 + 1
        return dataclasses.replace(dataset, items=items)

    def timed(call) -> float:  # type: ignore[no-untyped-def]
        started = time.perf_counter()
        call()
        return time.perf_counter() - started

    first = timed(lambda: cached_report_html_fragment(dataset))
    new_content = [
        timed(lambda i=i: cached_report_html_fragment(changed(i + 1))) for i in range(args.repeats)
    ]
    cached = [timed(lambda: cached_report_html_fragment(dataset)) for _ in range(7)]
    fingerprint = [timed(lambda: dataset_fingerprint(dataset, ci="ordinary")) for _ in range(7)]
    info = REPORT_FRAGMENTS.info()
    result = {
        "first_report_s": first,
        "new_content_report_s": statistics.median(new_content),
        "cached_view_s": statistics.median(cached),
        "fingerprint_s": statistics.median(fingerprint),
        "cache": info._asdict(),
        "load_average": os.getloadavg(),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(f"first report (with imports): {first:.2f} s")
        miss_s, hit_ms = result["new_content_report_s"], 1e3 * result["cached_view_s"]
        load = ", ".join(f"{v:.1f}" for v in result["load_average"])
        print(f"report of new content (cache miss): {miss_s:.2f} s (median of {args.repeats})")
        print(f"second view, same content (cache hit): {hit_ms:.1f} ms (median of 7; the")
        print(f"  fingerprint alone {1e3 * result['fingerprint_s']:.1f} ms)")
        print(f"cache: {info.hits} hits, {info.misses} misses; load average {load}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
