"""The report of a dataset computed once per content: what the dashboard's Results page shows.

A report costs seconds (the item-level mixed models most of all) and the page is opened again and
again while nothing changed. The cache key is a fingerprint of the dataset's *content* (every
table and setting of the :class:`~analysis.dataset.StudyDataset`, so the protocol hash, the
exclusions and the predictions too) and the report's options. A new answer, an exclusion or a
new protocol changes the fingerprint, so a stale report is never served and nothing has to be
invalidated; each worker process keeps its own small LRU, correct for any number of workers
(each computes a report at most once per content).
"""

from __future__ import annotations

import dataclasses
import hashlib
import threading
from collections import OrderedDict
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any, NamedTuple

import pandas as pd

if TYPE_CHECKING:
    from analysis.dataset import StudyDataset
    from analysis.report import CiKind

# Reports of the last few datasets: a rendered fragment with inline SVG figures is ~250 kB.
DEFAULT_MAX_ENTRIES = 8


def _frame_digest(frame: pd.DataFrame, digest: Any) -> None:
    digest.update(repr([(str(c), str(t)) for c, t in frame.dtypes.items()]).encode())
    digest.update(str(len(frame)).encode())
    if frame.empty:
        return
    try:
        hashed = pd.util.hash_pandas_object(frame, index=False)
        digest.update(hashed.to_numpy().tobytes())
    except TypeError:  # a column of unhashable objects (lists, dicts): its text then
        digest.update(frame.to_csv(index=False).encode())


def _canonical(value: Any) -> Any:
    """A repr-stable form of a setting: mappings sorted, objects by their fields."""
    if isinstance(value, Mapping):
        return tuple(sorted((str(k), _canonical(v)) for k, v in value.items()))
    if isinstance(value, list | tuple):
        return tuple(_canonical(v) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__name__, _canonical(dataclasses.asdict(value)))
    if hasattr(value, "__dict__") and not isinstance(value, type):
        return (type(value).__name__, _canonical(vars(value)))
    return repr(value)


def dataset_fingerprint(dataset: StudyDataset, **options: Any) -> str:
    """SHA-256 of everything in ``dataset`` and of ``options``: equal iff the report would be.

    Tables are hashed with pandas' vectorised row hashes (a few ms for thousands of answers),
    with their column names and dtypes; the other fields by a canonical repr.
    """
    digest = hashlib.sha256()
    for field in dataclasses.fields(dataset):
        value = getattr(dataset, field.name)
        digest.update(f"\0{field.name}\0".encode())
        if isinstance(value, pd.DataFrame):
            _frame_digest(value, digest)
        else:
            digest.update(repr(_canonical(value)).encode())
    digest.update(repr(_canonical(options)).encode())
    return digest.hexdigest()


class CacheInfo(NamedTuple):
    hits: int
    misses: int
    size: int


class ReportCache:
    """A thread-safe LRU of built values by key; one build per key even when asked at once."""

    def __init__(self, max_entries: int = DEFAULT_MAX_ENTRIES) -> None:
        if max_entries < 1:
            raise ValueError(f"max_entries must be at least 1, got {max_entries}")
        self.max_entries = max_entries
        self._values: OrderedDict[str, str] = OrderedDict()
        self._lock = threading.Lock()
        self._building: dict[str, threading.Lock] = {}
        self._hits = 0
        self._misses = 0

    def get_or_build(self, key: str, build: Callable[[], str]) -> str:
        """The value of ``key``, built by ``build()`` if absent (an exception is not cached)."""
        with self._lock:
            if key in self._values:
                self._values.move_to_end(key)
                self._hits += 1
                return self._values[key]
            key_lock = self._building.setdefault(key, threading.Lock())
        with key_lock:  # a second request for the same content waits for the first build
            with self._lock:
                if key in self._values:
                    self._values.move_to_end(key)
                    self._hits += 1
                    return self._values[key]
                self._misses += 1
            try:
                value = build()
            except BaseException:
                with self._lock:
                    self._building.pop(key, None)
                raise
            with self._lock:  # stored before the key's lock goes, so nobody builds it twice
                self._values[key] = value
                self._values.move_to_end(key)
                while len(self._values) > self.max_entries:
                    self._values.popitem(last=False)
                self._building.pop(key, None)
            return value

    def info(self) -> CacheInfo:
        with self._lock:
            return CacheInfo(self._hits, self._misses, len(self._values))

    def clear(self) -> None:
        with self._lock:
            self._values.clear()
            self._hits = self._misses = 0


REPORT_FRAGMENTS = ReportCache()


def cached_report_html_fragment(
    dataset: StudyDataset, *, ci: CiKind = "ordinary", robustness: bool = True
) -> str:
    """:func:`analysis.report.report_html_fragment` of ``dataset``, from the cache when the
    same content was reported before in this process."""
    from analysis.report import report_html_fragment

    key = dataset_fingerprint(dataset, ci=ci, robustness=robustness)
    return REPORT_FRAGMENTS.get_or_build(
        key, lambda: report_html_fragment(dataset, ci=ci, robustness=robustness)
    )
