"""What an admin does on the Accounts page beyond ``services.accounts``: change a role, give or
take the admin right - never so that no active admin is left."""

from __future__ import annotations

from sqlmodel import Session, col, select

from study_app.models import Experimenter
from study_app.services import audit
from study_app.services.accounts import AccountError, get_user
from study_app.statuses import Role


def _active_admins(db: Session) -> list[Experimenter]:
    statement = select(Experimenter).where(
        col(Experimenter.is_admin).is_(True), col(Experimenter.active).is_(True)
    )
    return list(db.exec(statement))


def _user(db: Session, username: str) -> Experimenter:
    user = get_user(db=db, username=username)
    if user is None:
        raise AccountError(f"no user {username!r}")
    return user


def set_role(*, db: Session, username: str, role: str, actor: str) -> Experimenter:
    """Make an account an experimenter (runs sessions) or an analyst (reads only)."""
    try:
        new_role = Role(role)
    except ValueError as exc:
        choices = ", ".join(r.value for r in Role)
        raise AccountError(f"unknown role {role!r}; choose one of {choices}") from exc
    user = _user(db, username)
    old = user.role
    user.role = new_role
    db.add(user)
    audit.log(
        db,
        actor=actor,
        action="user.role",
        about=user,
        details={"username": username, "from": str(old), "to": new_role.value},
    )
    db.flush()
    return user


def set_admin(*, db: Session, username: str, admin: bool, actor: str) -> Experimenter:
    """Give or take the admin right (the last active admin keeps it)."""
    user = _user(db, username)
    if not admin and [a.username for a in _active_admins(db)] == [user.username]:
        raise AccountError(f"{username!r} is the only admin; make another admin first")
    user.is_admin = admin
    db.add(user)
    audit.log(
        db,
        actor=actor,
        action="user.admin" if admin else "user.not_admin",
        about=user,
        details={"username": username},
    )
    db.flush()
    return user


def check_can_deactivate(*, db: Session, username: str) -> None:
    user = _user(db, username)
    if user.is_admin and [a.username for a in _active_admins(db)] == [user.username]:
        raise AccountError(f"{username!r} is the only active admin; make another admin first")


# What an account may do, least first: read; also run sessions and change data; also manage
# the accounts. ``study-app user promote/demote`` move an account along it.
LEVELS = ("analyst", "experimenter", "admin")


def has_active_admin(*, db: Session) -> bool:
    return bool(_active_admins(db))


def level_of(user: Experimenter) -> str:
    if user.is_admin and user.role == Role.EXPERIMENTER:
        return "admin"
    return str(Role(user.role).value)


def set_level(*, db: Session, username: str, level: str, actor: str) -> Experimenter:
    """Make an account an analyst, an experimenter or an admin (an experimenter who also
    manages the accounts); the last active admin cannot be made less."""
    if level not in LEVELS:
        raise AccountError(f"unknown level {level!r}; choose one of {', '.join(LEVELS)}")
    user = _user(db, username)
    role = Role.ANALYST if level == "analyst" else Role.EXPERIMENTER
    if user.is_admin != (level == "admin"):
        set_admin(db=db, username=username, admin=level == "admin", actor=actor)
    if user.role != role:
        set_role(db=db, username=username, role=role.value, actor=actor)
    return user
