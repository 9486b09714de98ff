"""Experimenter accounts: create, authenticate (argon2 hashes), change password, deactivate.

Two roles: ``experimenter`` runs sessions and changes data; ``analyst`` reads results and
exports but changes nothing (the API refuses every changing request of an analyst with 403).
Passwords are never stored, only their argon2id hashes (``argon2-cffi`` defaults, which
follow RFC 9106's recommendations and are re-hashed on login when the defaults change).
"""

from __future__ import annotations

import re
import unicodedata
from functools import lru_cache

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError
from sqlalchemy import func
from sqlmodel import Session, col, select

from study_app.models import ROLES, Experimenter
from study_app.services import audit, login_sessions
from study_app.statuses import Role

MIN_PASSWORD_CHARS = 8
MAX_PASSWORD_CHARS = 1024
USERNAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,79}$")

_hasher = PasswordHasher()


@lru_cache(maxsize=1)
def _dummy_hash() -> str:
    # Verified against when the username is unknown, so that a wrong name costs as long as a
    # wrong password and response times do not reveal which accounts exist.
    return _hasher.hash("not-a-real-password")


class AccountError(ValueError):
    """An account operation that cannot be done; the message says why."""


def hash_password(password: str) -> str:
    """The argon2id hash of ``password`` (checked for length first)."""
    check_password(password)
    return _hasher.hash(password)


def check_password(password: str) -> None:
    """Refuse passwords that are too short or absurdly long (``AccountError``)."""
    if len(password) < MIN_PASSWORD_CHARS:
        raise AccountError(f"a password needs at least {MIN_PASSWORD_CHARS} characters")
    if len(password) > MAX_PASSWORD_CHARS:
        raise AccountError(f"a password may have at most {MAX_PASSWORD_CHARS} characters")


def verify_password(*, password_hash: str, password: str) -> bool:
    """True when ``password`` matches ``password_hash``."""
    try:
        return _hasher.verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False


def normalise_username(username: str) -> str:
    """The form of a user name that login, the login throttle and uniqueness compare.

    NFKC folds full-width and compatibility forms (``ｄａｖｅ``, ``dave\u3000``), ``strip``
    drops the surrounding spaces NFKC leaves, ``casefold`` makes ``Dave`` and ``dave`` one name.
    """
    return unicodedata.normalize("NFKC", username).strip().casefold()


def get_user(*, db: Session, username: str) -> Experimenter | None:
    """The account whose normalised name is ``username``'s (names are ASCII when created)."""
    name = normalise_username(username)
    return db.exec(
        select(Experimenter).where(func.lower(col(Experimenter.username)) == name)
    ).first()


def list_users(*, db: Session) -> list[Experimenter]:
    return list(db.exec(select(Experimenter).order_by(col(Experimenter.username))))


def create_user(
    *, db: Session, username: str, password: str, role: str, actor: str = "system"
) -> Experimenter:
    """Add an account; ``AccountError`` for a taken name, a bad role or a weak password."""
    username = username.strip()
    if not USERNAME_PATTERN.match(username):
        raise AccountError(
            f"invalid username {username!r}: use 1-80 letters, digits, '.', '_' or '-', "
            "starting with a letter or digit"
        )
    if role not in ROLES:
        raise AccountError(f"unknown role {role!r}; choose one of {', '.join(ROLES)}")
    if get_user(db=db, username=username) is not None:
        raise AccountError(f"user {username!r} already exists")
    user = Experimenter(username=username, password_hash=hash_password(password), role=Role(role))
    db.add(user)
    db.flush()
    audit.log(
        db,
        actor=actor,
        action="user.create",
        about=user,
        details={"username": username, "role": role},
    )
    return user


def set_password(*, db: Session, username: str, password: str, actor: str = "system") -> None:
    """Replace a user's password."""
    user = get_user(db=db, username=username)
    if user is None:
        raise AccountError(f"no user {username!r}")
    user.password_hash = hash_password(password)
    db.add(user)
    assert user.id is not None
    # Whoever knew the old password may hold a session: every session of the user ends.
    login_sessions.revoke_user_sessions(db=db, experimenter_id=user.id)
    audit.log(
        db,
        actor=actor,
        action="user.password",
        about=user,
        details={"username": username},
    )
    db.flush()


def set_active(*, db: Session, username: str, active: bool, actor: str = "system") -> None:
    """Deactivate (or reactivate) an account; a deactivated user cannot log in."""
    user = get_user(db=db, username=username)
    if user is None:
        raise AccountError(f"no user {username!r}")
    user.active = active
    db.add(user)
    if not active:
        assert user.id is not None
        login_sessions.revoke_user_sessions(db=db, experimenter_id=user.id)
    audit.log(
        db,
        actor=actor,
        action="user.activate" if active else "user.deactivate",
        about=user,
        details={"username": username},
    )
    db.flush()


def authenticate(*, db: Session, username: str, password: str) -> Experimenter | None:
    """The active user with that name and password, or None (same cost either way)."""
    user = get_user(db=db, username=username)
    if user is None or not user.active:
        verify_password(password_hash=_dummy_hash(), password=password)
        return None
    if not verify_password(password_hash=user.password_hash, password=password):
        return None
    if _hasher.check_needs_rehash(user.password_hash):
        user.password_hash = _hasher.hash(password)
        db.add(user)
        db.flush()
    return user
