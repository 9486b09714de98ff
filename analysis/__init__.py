"""Statistics of a within-participant study: load tidy tables, test, describe, plot, export.

The package reads tidy :class:`pandas.DataFrame` tables only (a :class:`StudyDataset`) and knows
nothing of the web app or its database. Every module is imported by the caller when needed (even
:class:`StudyDataset` on first use), so ``import analysis.power`` does not pull in pandas.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from analysis.dataset import StudyDataset

__all__ = ["StudyDataset"]


def __getattr__(name: str) -> Any:
    if name == "StudyDataset":
        from analysis.dataset import StudyDataset

        return StudyDataset
    raise AttributeError(f"module 'analysis' has no attribute {name!r}")
