"""Coding of observed human-human crossings and the paper's Table 1 (docs/paper.md §1).

In the paper's observation study (Sec. 3) pairs of people - a shop clerk and a customer -
crossed in a store aisle, and each person of each crossing was coded into one of three
patterns. An observer records one row per person and crossing; ``table1`` counts patterns by
role, with totals, exactly as the paper's Table 1 is laid out.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlmodel import Session, col, select

from study_app.models import OBSERVATION_PATTERNS, ObservedCrossing
from study_app.services import audit

OBSERVATION_ROLES = ("clerk", "customer")
PATTERN_LABELS = {
    "step-slide-rotate": "step - slide - rotate",
    "step-noslide-rotate": "step - no slide - rotate",
    "step-noslide-norotate": "step - no slide - no rotate",
}
ROLE_LABELS = {"clerk": "clerk", "customer": "customer"}
# The paper's Table 1 (54 crossings, 108 codings), for comparison with a new coding.
PAPER_TABLE1 = {
    "step-slide-rotate": {"clerk": 53, "customer": 46},
    "step-noslide-rotate": {"clerk": 1, "customer": 2},
    "step-noslide-norotate": {"clerk": 0, "customer": 6},
}


class ObservationError(ValueError):
    """A coding that cannot be stored; the message names the problem."""


def record(
    *,
    db: Session,
    study_id: int,
    pair: str,
    role: str,
    pattern: str,
    crossing_number: int = 1,
    note: str | None = None,
    observer: str | None = None,
) -> ObservedCrossing:
    """Store one person's coded behaviour in one crossing."""
    pair = pair.strip()
    if not pair:
        raise ObservationError("pair: give the pair's name or number")
    if len(pair) > 40:
        raise ObservationError("pair: at most 40 characters")
    if role not in OBSERVATION_ROLES:
        raise ObservationError(f"role: {role!r} is not one of {', '.join(OBSERVATION_ROLES)}")
    if pattern not in OBSERVATION_PATTERNS:
        raise ObservationError(
            f"pattern: {pattern!r} is not one of {', '.join(OBSERVATION_PATTERNS)}"
        )
    if crossing_number < 1:
        raise ObservationError(f"crossing_number: must be 1 or more, got {crossing_number}")
    duplicate = db.exec(
        select(ObservedCrossing).where(
            ObservedCrossing.study_id == study_id,
            ObservedCrossing.pair == pair,
            ObservedCrossing.crossing_number == crossing_number,
            ObservedCrossing.role == role,
        )
    ).first()
    if duplicate is not None:
        raise ObservationError(
            f"the {role} of pair {pair}, crossing {crossing_number} is already coded "
            f"(row {duplicate.id}); delete that row first to re-code it"
        )
    row = ObservedCrossing(
        study_id=study_id,
        pair=pair,
        crossing_number=crossing_number,
        role=role,
        pattern=pattern,
        note=(note or "").strip() or None,
        observer=observer,
    )
    db.add(row)
    db.flush()
    audit.log(
        db,
        actor=observer or "system",
        action="observation.record",
        about=row,
        details={"pair": pair, "crossing": crossing_number, "role": role, "pattern": pattern},
    )
    return row


def delete(*, db: Session, study_id: int, observation_id: int, actor: str = "system") -> None:
    """Remove a mistaken coding (the audit log keeps what it was)."""
    row = db.get(ObservedCrossing, observation_id)
    if row is None or row.study_id != study_id:
        raise ObservationError(f"no observation with id {observation_id}")
    audit.log(
        db,
        actor=actor,
        action="observation.delete",
        about=row,
        details={
            "pair": row.pair,
            "crossing": row.crossing_number,
            "role": row.role,
            "pattern": row.pattern,
        },
    )
    db.delete(row)
    db.flush()


def list_observations(*, db: Session, study_id: int) -> list[ObservedCrossing]:
    statement = (
        select(ObservedCrossing)
        .where(ObservedCrossing.study_id == study_id)
        .order_by(col(ObservedCrossing.id))
    )
    return list(db.exec(statement))


@dataclass(frozen=True)
class Table1:
    """Counts of patterns (rows) by role (columns), with row and column totals."""

    counts: dict[str, dict[str, int]]
    row_totals: dict[str, int]
    column_totals: dict[str, int]
    total: int
    crossings: int

    def as_rows(self) -> list[dict[str, object]]:
        """One dict per pattern plus a total row, for templates, JSON and CSV."""
        rows: list[dict[str, object]] = []
        for pattern in OBSERVATION_PATTERNS:
            rows.append(
                {
                    "pattern": pattern,
                    "label": PATTERN_LABELS[pattern],
                    **self.counts[pattern],
                    "total": self.row_totals[pattern],
                }
            )
        rows.append(
            {"pattern": "total", "label": "total", **self.column_totals, "total": self.total}
        )
        return rows

    def to_markdown(self) -> str:
        """The table as the paper prints it, in Markdown."""
        lines = ["| pattern | clerk | customer | total |", "|---|---|---|---|"]
        for row in self.as_rows():
            cells = [row["label"], row["clerk"], row["customer"], row["total"]]
            lines.append("| " + " | ".join(str(c) for c in cells) + " |")
        return "\n".join(lines) + "\n"


def table1(observations: list[ObservedCrossing]) -> Table1:
    """Table 1 of the paper for ``observations`` (pure: counts only)."""
    counts = {p: {r: 0 for r in OBSERVATION_ROLES} for p in OBSERVATION_PATTERNS}
    crossings = set()
    for row in observations:
        counts[row.pattern][row.role] += 1
        crossings.add((row.pair, row.crossing_number))
    row_totals = {p: sum(counts[p].values()) for p in OBSERVATION_PATTERNS}
    column_totals = {r: sum(counts[p][r] for p in OBSERVATION_PATTERNS) for r in OBSERVATION_ROLES}
    return Table1(
        counts=counts,
        row_totals=row_totals,
        column_totals=column_totals,
        total=sum(row_totals.values()),
        crossings=len(crossings),
    )
