"""Server-side login sessions: the cookie holds a random token, the database decides if it counts.

A login stores the SHA-256 of a fresh 256-bit token (never the token) with its user and expiry;
every request looks it up. Logout revokes that session, a password change or deactivation
revokes every session of the user, at once and in every worker. A cookie signed with a leaked
secret key is still refused: it would need a token the database knows.

Rows are kept a day past their expiry (so "why was I logged out" can still be answered from the
table), then each new login deletes them: the table holds the live sessions and the last day's.
"""

from __future__ import annotations

import hashlib
import secrets
from datetime import timedelta

from sqlalchemy import delete, update
from sqlmodel import Session, col, select

from study_app.models import Experimenter, LoginSession, utcnow

TOKEN_BYTES = 32
KEEP_EXPIRED_FOR = timedelta(days=1)


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8", "surrogatepass")).hexdigest()


def open_session(
    *, db: Session, user: Experimenter, lifetime_s: float, client_ip: str | None = None
) -> str:
    """A new session of ``user``; the token to put into the cookie."""
    assert user.id is not None
    purge_expired_sessions(db=db)
    token = secrets.token_urlsafe(TOKEN_BYTES)
    db.add(
        LoginSession(
            token_sha256=_digest(token),
            experimenter_id=user.id,
            expires_at=utcnow() + timedelta(seconds=lifetime_s),
            client_ip=(client_ip or "")[:64] or None,
        )
    )
    db.flush()
    return token


def purge_expired_sessions(*, db: Session) -> int:
    """Delete sessions that expired more than a day ago; how many went."""
    result = db.exec(
        delete(LoginSession).where(col(LoginSession.expires_at) < utcnow() - KEEP_EXPIRED_FOR)
    )
    return int(getattr(result, "rowcount", 0) or 0)


def user_of_token(*, db: Session, token: str) -> Experimenter | None:
    """The active user of a live (not revoked, not expired) session, else None."""
    if not token or len(token) > 100:
        return None
    row = db.exec(
        select(LoginSession, Experimenter)
        .join(Experimenter, col(Experimenter.id) == LoginSession.experimenter_id)
        .where(
            LoginSession.token_sha256 == _digest(token),
            col(LoginSession.revoked_at).is_(None),
            col(LoginSession.expires_at) > utcnow(),
            col(Experimenter.active).is_(True),
        )
    ).first()
    return None if row is None else row[1]


def revoke_session(*, db: Session, token: str) -> None:
    """End one session (logout)."""
    db.exec(
        update(LoginSession)
        .where(col(LoginSession.token_sha256) == _digest(token))
        .where(col(LoginSession.revoked_at).is_(None))
        .values(revoked_at=utcnow())
    )


def revoke_user_sessions(*, db: Session, experimenter_id: int) -> int:
    """End every session of a user (password change, deactivation); how many were live."""
    result = db.exec(
        update(LoginSession)
        .where(col(LoginSession.experimenter_id) == experimenter_id)
        .where(col(LoginSession.revoked_at).is_(None))
        .values(revoked_at=utcnow())
    )
    return int(getattr(result, "rowcount", 0) or 0)
