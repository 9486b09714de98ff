"""The audit log's hash chain: each event carries the hash of the one before it.

An event's ``hash`` is the SHA-256 of a canonical JSON form of its place in the chain (``seq``),
the previous event's hash (``prev_hash``) and every field it records (study, time, actor,
action, target, details). The one row of ``audit_chain_head`` holds the last link; taking the
next one updates that row inside the transaction of the change it describes, so concurrent
writers queue for it and the chain has no forks.

`verify` walks the chain from the first event and names the first broken link: an event whose
fields were changed (``INSERT OR REPLACE``, an ``UPDATE`` with the triggers dropped), a deleted
event (a gap in ``seq``), an event added outside the app (no ``seq``, or beyond the head), a
deleted last event (the head points past the end) and a missing append-only trigger.

What this promises is *tamper evidence*: an edit made through SQL shows. Someone holding the
database files can rewrite the whole chain after their edit; the signed backups
(``cli/backup.py``) record the chain's head, so such a rewrite is caught against any backup
taken before it (``study-app audit verify --backup DIR``).
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Generator, Iterator
from contextlib import closing
from dataclasses import asdict, dataclass, replace
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import Connection, Engine, select, text, update
from sqlalchemy.exc import SQLAlchemyError
from sqlmodel import Session

from study_app.models import AuditChainHead, AuditEvent

logger = logging.getLogger(__name__)
GENESIS_HASH = "0" * 64
CHAIN_VERSION = 1  # part of every hashed form: a later change of the form is a new version
_READ_CHUNK = 1000
_EVENTS = AuditEvent.__table__  # type: ignore[attr-defined]
_HEAD = AuditChainHead.__table__  # type: ignore[attr-defined]

# The triggers the migrations create; a missing one is a broken chain (someone dropped it).
EXPECTED_TRIGGERS = {
    "sqlite": ("audit_event_no_update", "audit_event_no_delete", "audit_event_no_replace"),
    "postgresql": ("audit_event_no_change", "audit_event_no_truncate"),
}


def _time(value: datetime | str) -> str:
    if isinstance(value, str):  # a raw SQLite value read without the column's type
        value = datetime.fromisoformat(value)
    if value.tzinfo is None:  # SQLite keeps no time zone; every time is stored in UTC
        value = value.replace(tzinfo=UTC)
    return value.astimezone(UTC).isoformat(timespec="microseconds")


def link_hash(
    *,
    seq: int,
    prev_hash: str,
    study_id: int | None,
    at: datetime | str,
    actor: str,
    action: str,
    target_type: str,
    target_id: int | None,
    details: Any,
) -> str:
    """The SHA-256 (hex) of one event's canonical form (see the module docstring)."""
    form = {
        "v": CHAIN_VERSION,
        "seq": seq,
        "prev_hash": prev_hash,
        "study_id": study_id,
        "at": _time(at),
        "actor": actor,
        "action": action,
        "target_type": target_type,
        "target_id": target_id,
        "details": details if details is not None else {},
    }
    canonical = json.dumps(form, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


def next_link(db: Session) -> tuple[int, str]:
    """Take the next place in the chain: its ``seq`` and the hash before it.

    The ``UPDATE`` locks the head row until the transaction ends (PostgreSQL's row lock,
    SQLite's write lock), so the caller must store the event and `advance_head` in the same
    transaction.
    """
    head = _HEAD
    taken = db.execute(update(head).where(head.c.id == 1).values(seq=head.c.seq + 1))
    if getattr(taken, "rowcount", 1) == 0:  # a database created without the migration's row
        db.execute(head.insert().values(id=1, seq=1, last_hash=GENESIS_HASH))
    seq, prev_hash = db.execute(select(head.c.seq, head.c.last_hash).where(head.c.id == 1)).one()
    return int(seq), str(prev_hash)


def seal(db: Session, event: AuditEvent) -> AuditEvent:
    """Give ``event`` its place and hash in the chain and move the head to it."""
    # Hash what the database will give back: JSON's own types (tuples become lists, ...).
    event.details = json.loads(json.dumps(event.details or {}))
    seq, prev_hash = next_link(db)
    event.seq = seq
    event.prev_hash = prev_hash
    event.hash = link_hash(
        seq=seq,
        prev_hash=prev_hash,
        study_id=event.study_id,
        at=event.at,
        actor=event.actor,
        action=event.action,
        target_type=event.target_type,
        target_id=event.target_id,
        details=event.details,
    )
    head = _HEAD
    db.execute(update(head).where(head.c.id == 1).values(last_hash=event.hash))
    return event


# ----------------------------------------------------------------------------- verification


@dataclass(frozen=True)
class BrokenLink:
    """The first place where the chain does not hold."""

    seq: int | None
    event_id: int | None
    problem: str


@dataclass(frozen=True)
class ChainReport:
    """What `verify` found: how many events it checked, the head, the first broken link."""

    events: int
    head_seq: int
    head_hash: str
    broken: BrokenLink | None
    missing_trigger: str | None = None

    @property
    def ok(self) -> bool:
        return self.broken is None and self.missing_trigger is None

    def as_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "events": self.events,
            "head_seq": self.head_seq,
            "head_hash": self.head_hash,
            "broken": asdict(self.broken) if self.broken else None,
            "missing_trigger": self.missing_trigger,
        }

    def describe(self) -> str:
        if self.ok:
            return f"audit log intact: {self.events} event(s), head {self.head_hash[:12]}"
        lines = []
        if self.broken is not None:
            where = f"seq {self.broken.seq}" if self.broken.seq is not None else "outside the chain"
            ident = f", event id {self.broken.event_id}" if self.broken.event_id is not None else ""
            lines.append(f"audit log broken at {where}{ident}: {self.broken.problem}")
        if self.missing_trigger is not None:
            lines.append(f"audit log unguarded: {self.missing_trigger}")
        return "; ".join(lines)


_COLUMNS = (
    "id",
    "seq",
    "prev_hash",
    "hash",
    "study_id",
    "at",
    "actor",
    "action",
    "target_type",
    "target_id",
    "details",
)


def _events(connection: Connection) -> Generator[Any, None, None]:
    table = _EVENTS
    columns = [table.c[name] for name in _COLUMNS]
    statement = select(*columns).where(table.c.seq.is_not(None)).order_by(table.c.seq)
    # A server-side cursor on PostgreSQL: closed here even when the walk stops early.
    with connection.execution_options(yield_per=_READ_CHUNK).execute(statement) as result:
        yield from result


def _missing_trigger(connection: Connection) -> str | None:
    dialect = connection.dialect.name
    if dialect == "sqlite":
        query = text("SELECT name FROM sqlite_master WHERE type = 'trigger'")
    else:
        query = text(
            "SELECT tgname FROM pg_trigger WHERE tgrelid = 'audit_event'::regclass "
            "AND tgenabled <> 'D'"
        )
    present = set(connection.execute(query).scalars())
    for name in EXPECTED_TRIGGERS.get(dialect, ()):
        if name not in present:
            return f"the append-only trigger {name} is missing or disabled"
    return None


def verify(connection: Connection) -> ChainReport:
    """Walk the whole chain (oldest first): its first broken link and a missing trigger."""
    missing = _missing_trigger(connection)
    report = _walk(connection)
    return replace(report, missing_trigger=missing) if missing else report


def _walk(connection: Connection) -> ChainReport:
    table = _EVENTS
    head = _HEAD
    head_row = connection.execute(
        select(head.c.seq, head.c.last_hash).where(head.c.id == 1)
    ).first()
    head_seq, head_hash = (int(head_row[0]), str(head_row[1])) if head_row else (0, GENESIS_HASH)

    def report(events: int, broken: BrokenLink | None) -> ChainReport:
        return ChainReport(events=events, head_seq=head_seq, head_hash=head_hash, broken=broken)

    outside = connection.execute(
        select(table.c.id).where(table.c.seq.is_(None)).order_by(table.c.id).limit(1)
    ).scalar()
    if outside is not None:
        return report(
            0, BrokenLink(None, int(outside), "an event outside the chain (added by SQL)")
        )
    with closing(_events(connection)) as events:
        return _walk_links(events, report, head_seq, head_hash)


def _walk_links(
    events: Iterator[Any],
    report: Callable[[int, BrokenLink | None], ChainReport],
    head_seq: int,
    head_hash: str,
) -> ChainReport:
    expected_seq, prev_hash, count = 1, GENESIS_HASH, 0
    for row in events:
        event = row._mapping
        seq = int(event["seq"])
        if seq > head_seq:
            return report(
                count,
                BrokenLink(
                    seq, event["id"], f"beyond the chain's head, seq {head_seq}: added by SQL"
                ),
            )
        if seq != expected_seq:
            return report(
                count,
                BrokenLink(
                    expected_seq,
                    None,
                    f"event(s) seq {expected_seq}..{seq - 1} are missing (deleted)",
                ),
            )
        if event["prev_hash"] != prev_hash:
            return report(
                count,
                BrokenLink(seq, event["id"], "its prev_hash is not the hash of the event before"),
            )
        recomputed = link_hash(
            seq=seq,
            prev_hash=prev_hash,
            study_id=event["study_id"],
            at=event["at"],
            actor=event["actor"],
            action=event["action"],
            target_type=event["target_type"],
            target_id=event["target_id"],
            details=event["details"],
        )
        if recomputed != event["hash"]:
            return report(
                count, BrokenLink(seq, event["id"], "its fields do not match its hash (changed)")
            )
        prev_hash, expected_seq, count = event["hash"], seq + 1, count + 1
    if expected_seq - 1 != head_seq:
        return report(
            count,
            BrokenLink(
                expected_seq,
                None,
                f"the chain ends at seq {expected_seq - 1} but its head is seq {head_seq}: "
                "the last event(s) were deleted",
            ),
        )
    if prev_hash != head_hash:
        return report(
            count, BrokenLink(head_seq, None, "the head's hash is not the last event's (rewritten)")
        )
    return report(count, None)


def anchor(report: ChainReport) -> dict[str, Any]:
    """What a backup records of the chain: its head (checked later by `verify_against_anchor`)."""
    return {"ok": report.ok, "head_seq": report.head_seq, "head_hash": report.head_hash}


def verify_against_anchor(connection: Connection, recorded: dict[str, Any]) -> str | None:
    """None when the event at the recorded head still has the recorded hash; else the problem."""
    seq, digest = int(recorded.get("head_seq", 0)), str(recorded.get("head_hash", ""))
    if seq == 0:
        return None
    table = _EVENTS
    found = connection.execute(select(table.c.hash).where(table.c.seq == seq)).scalar()
    if found is None:
        return f"the backup's head, seq {seq}, is no longer in the chain"
    if found != digest:
        return f"the event at the backup's head, seq {seq}, has another hash: chain rewritten"
    return None


def _owner_warning(connection: Connection) -> str | None:
    if connection.dialect.name != "postgresql":
        return None
    owns = connection.execute(
        text(
            "SELECT pg_get_userbyid(relowner) = current_user FROM pg_class "
            "WHERE oid = 'audit_event'::regclass"
        )
    ).scalar()
    if owns:
        return (
            "the app's database role owns audit_event and could drop its triggers: connect "
            "with a role granted by 'study-app db grant' (docs/security.md)"
        )
    return None


def check_audit_log(engine: Engine) -> str:
    """The start-up check: "ok", or what is wrong (also logged as an error or a warning)."""
    try:
        with engine.connect() as connection:
            report = verify(connection)
            warning = _owner_warning(connection)
    except SQLAlchemyError as error:
        logger.error("cannot verify the audit log: %s", error)
        return f"unchecked: {type(error).__name__}"
    if not report.ok:
        logger.error("%s (run 'study-app audit verify')", report.describe())
        return report.describe()
    if warning:
        logger.warning(warning)
        return f"ok; {warning}"
    return "ok"
