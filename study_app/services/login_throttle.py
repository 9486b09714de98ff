"""The login throttle: attempts counted per client IP and per IP + account, in the database.

Policy (docs/dashboard.md, "Security notes"):

* Every login attempt is *reserved* before its password is checked, by one ``UPDATE`` per key
  that only succeeds while the key is not backing off. Parallel attempts therefore all count
  and at most the allowed number of them reach the (costly) password check.
* Key **IP + account** (the account name normalised as login normalises it): 5 attempts free;
  from then on each further attempt must wait a back-off that doubles from 30 s up to 15 min.
  A successful login clears the key.
* Key **IP**: 30 attempts free (a lab PC shared by several experimenters), then the same
  back-off; a successful login gives its attempt back.
* A key that has been quiet for 15 min is forgotten.

There is deliberately no lock per account alone: whoever guesses from one address slows down
only that address, and the account's owner logs in from theirs. Several workers share the
counts (they live in the database); a restart does not reset them.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass

from sqlalchemy import Executable, Update, case, delete, literal, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.engine import Connection, Engine

from study_app.models import LoginThrottle

FREE_ATTEMPTS_PER_ACCOUNT = 5
FREE_ATTEMPTS_PER_IP = 30
FIRST_DELAY_S = 30.0
MAX_DELAY_S = 900.0
FORGET_AFTER_S = 900.0

_TABLE = LoginThrottle.__table__  # type: ignore[attr-defined]


@dataclass(frozen=True)
class ThrottleKey:
    """One counter: its stored key and how many attempts it allows before backing off."""

    key: str
    free_attempts: int


def keys_for(*, client_ip: str, account: str) -> tuple[ThrottleKey, ThrottleKey]:
    """The (IP + account, IP) keys of an attempt; ``account`` already normalised."""

    def digest(text: str) -> str:
        # Hashed: any length of name fits the column, and the table holds no account names.
        return hashlib.sha256(text.encode("utf-8", "surrogatepass")).hexdigest()[:40]

    return (
        ThrottleKey("acct:" + digest(f"{client_ip}\x1f{account}"), FREE_ATTEMPTS_PER_ACCOUNT),
        ThrottleKey("ip:" + digest(client_ip), FREE_ATTEMPTS_PER_IP),
    )


def _insert_if_missing(engine: Engine, key: str, now_s: float) -> Executable:
    # A new row looks "just used" (last attempt now), so the clean-up of forgotten rows by a
    # parallel attempt cannot delete it between this insert and the reserving update.
    values = {
        "key": key,
        "attempts": 0,
        "delay_s": 0.0,
        "next_allowed_at_s": 0.0,
        "last_attempt_at_s": now_s,
    }
    if engine.dialect.name == "postgresql":
        return postgresql.insert(_TABLE).values(**values).on_conflict_do_nothing()
    return sqlite.insert(_TABLE).values(**values).on_conflict_do_nothing()


def _reserve_statement(key: ThrottleKey, now_s: float) -> Update:
    c = _TABLE.c
    forgotten = c.last_attempt_at_s < now_s - FORGET_AFTER_S
    attempts = case((forgotten, literal(1)), else_=c.attempts + 1)
    # The back-off starts with the attempt that uses up the free ones and doubles after.
    doubled = case((c.delay_s * 2 > MAX_DELAY_S, MAX_DELAY_S), else_=c.delay_s * 2)
    delay = case(
        (forgotten, 0.0 if key.free_attempts > 1 else FIRST_DELAY_S),
        (c.attempts + 1 < key.free_attempts, 0.0),
        (c.delay_s <= 0, FIRST_DELAY_S),
        else_=doubled,
    )
    return (
        update(_TABLE)
        .where(c.key == key.key, c.next_allowed_at_s <= now_s)
        .values(
            attempts=attempts,
            delay_s=delay,
            next_allowed_at_s=now_s + delay,
            last_attempt_at_s=now_s,
        )
    )


def _blocked_for_s(
    connection: Connection, keys: tuple[ThrottleKey, ...], now_s: float
) -> float | None:
    # A read, no write: while a key backs off, a flood of attempts costs the database nothing.
    rows = connection.execute(
        select(_TABLE.c.key, _TABLE.c.next_allowed_at_s).where(
            _TABLE.c.key.in_([k.key for k in keys])
        )
    ).all()
    waits = [float(next_at) - now_s for _key, next_at in rows if float(next_at) > now_s]
    return max(1.0, max(waits)) if waits else None


def reserve_attempt(
    *, engine: Engine, keys: tuple[ThrottleKey, ...], now_s: float | None = None
) -> float | None:
    """Count one attempt on every key; None if it may go on, else seconds to wait.

    Keys are tried in order; a refused key stops there (the later keys are not charged). All
    of it is one short transaction; an attempt refused by the first read writes nothing.
    """
    now_s = time.time() if now_s is None else now_s
    with engine.connect() as connection:
        wait = _blocked_for_s(connection, keys, now_s)
    if wait is not None:
        return wait
    with engine.begin() as connection:
        for key in keys:
            created = connection.execute(_insert_if_missing(engine, key.key, now_s))
            if created.rowcount == 1:
                # A new key: the moment to forget the keys that have been quiet long enough.
                connection.execute(
                    delete(_TABLE).where(
                        _TABLE.c.last_attempt_at_s < now_s - FORGET_AFTER_S,
                        _TABLE.c.next_allowed_at_s < now_s,
                    )
                )
            reserved = connection.execute(_reserve_statement(key, now_s))
            if reserved.rowcount == 1:
                continue
            # Another attempt reserved the last free one in the meantime.
            next_allowed = connection.execute(
                select(_TABLE.c.next_allowed_at_s).where(_TABLE.c.key == key.key)
            ).scalar_one_or_none()
            return max(1.0, float(next_allowed or now_s) - now_s)
    return None


def attempt_succeeded(*, engine: Engine, keys: tuple[ThrottleKey, ...]) -> None:
    """A correct password: clear the IP + account key, give the IP its attempt back."""
    account_key, *others = keys
    with engine.begin() as connection:
        connection.execute(delete(_TABLE).where(_TABLE.c.key == account_key.key))
        for key in others:
            connection.execute(
                update(_TABLE)
                .where(_TABLE.c.key == key.key, _TABLE.c.attempts > 0)
                .values(attempts=_TABLE.c.attempts - 1)
            )
