"""``study-app user``: dashboard accounts (experimenters run sessions, analysts only read)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    from sqlmodel import Session

from study_app.cli._common import EXIT_FAILURE, fail, print_json

user_app = typer.Typer(
    help="Manage dashboard accounts: experimenters run sessions, analysts read results.",
    no_args_is_help=True,
)


def _read_password(*, from_stdin: bool) -> str:
    if from_stdin:
        line = sys.stdin.readline()
        password = line.rstrip("\r\n")
        if not password:
            fail("--password-stdin: no password on standard input")
        return password
    if not sys.stdin.isatty():
        fail("no terminal to ask for the password; pipe it in with --password-stdin")
    prompted: str = typer.prompt("Password", hide_input=True, confirmation_prompt=True)
    return prompted


@contextmanager
def _accounts_db() -> Iterator[Session]:
    """A session on STUDY_APP_DATABASE_URL; account errors and database errors end the command.

    The caller commits; an ``AccountError`` exits 2 with its message, a database that cannot
    be used exits 1 and says to run ``study-app db init``.
    """
    from sqlalchemy.exc import SQLAlchemyError
    from sqlmodel import Session

    from study_app.db import make_engine
    from study_app.services.accounts import AccountError
    from study_app.settings import get_settings

    engine = make_engine(get_settings().database_url)
    try:
        with Session(engine) as db:
            yield db
    except AccountError as exc:
        fail(str(exc))
    except SQLAlchemyError as exc:
        fail(
            f"cannot use the database ({type(exc).__name__}); run 'study-app db init' first",
            code=EXIT_FAILURE,
        )
    finally:
        engine.dispose()


def _checked_password(*, from_stdin: bool) -> str:
    from study_app.services.accounts import AccountError, check_password

    password = _read_password(from_stdin=from_stdin)
    try:
        check_password(password)
    except AccountError as exc:
        fail(str(exc))
    return password


@user_app.command("add")
def add_command(
    name: str = typer.Argument(..., help="Login name: letters, digits, '.', '_' or '-'."),
    role: str = typer.Option(
        "experimenter",
        "--role",
        help="experimenter (runs sessions, changes data) or analyst (reads results only).",
    ),
    password_stdin: bool = typer.Option(
        False,
        "--password-stdin",
        help="Read the password from the first line of standard input instead of a prompt.",
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the new account as JSON."),
    admin: bool = typer.Option(
        False, "--admin", help="Also manages the accounts (the dashboard's Accounts page)."
    ),
) -> None:
    """Add a dashboard account to STUDY_APP_DATABASE_URL; the password is asked for twice.

    The first experimenter's account (while no active admin exists) is also made an admin, so
    that someone can manage the accounts from the dashboard.
    """
    from study_app.models import ROLES
    from study_app.services.account_admin import has_active_admin, set_admin
    from study_app.services.accounts import create_user

    if role not in ROLES:
        fail(f"--role: unknown role {role!r}; choose one of {', '.join(ROLES)}")
    password = _checked_password(from_stdin=password_stdin)
    with _accounts_db() as db:
        first = not has_active_admin(db=db) and role == "experimenter"
        user = create_user(db=db, username=name, password=password, role=role, actor="cli")
        if admin or first:
            db.flush()
            set_admin(db=db, username=user.username, admin=True, actor="cli")
        db.commit()
        db.refresh(user)
        has_admin = has_active_admin(db=db)
        out = {
            "id": user.id,
            "username": user.username,
            "role": user.role,
            "admin": user.is_admin,
        }
    if as_json:
        print_json(out)
    else:
        admin_words = " and admin" if out["admin"] else ""
        why = " (the first: it manages the accounts)" if out["admin"] and not admin else ""
        typer.echo(f"user '{out['username']}' added as {out['role']}{admin_words}{why}", err=True)
    if not has_admin:
        typer.echo(
            "no account manages the accounts yet: "
            "`study-app user promote NAME --to admin` makes an experimenter an admin",
            err=True,
        )


@user_app.command("passwd")
def passwd_command(
    name: str = typer.Argument(..., help="Login name of the account."),
    password_stdin: bool = typer.Option(
        False, "--password-stdin", help="Read the new password from standard input."
    ),
) -> None:
    """Set a new password for an account."""
    from study_app.services.accounts import set_password

    password = _checked_password(from_stdin=password_stdin)
    with _accounts_db() as db:
        set_password(db=db, username=name, password=password, actor="cli")
        db.commit()
    typer.echo(f"password of '{name}' changed", err=True)


@user_app.command("deactivate")
def deactivate_command(
    name: str = typer.Argument(..., help="Login name of the account."),
    reactivate: bool = typer.Option(False, "--reactivate", help="Allow the account again."),
) -> None:
    """Stop an account from logging in (its audit history stays; the last admin stays)."""
    from study_app.services.account_admin import check_can_deactivate
    from study_app.services.accounts import set_active

    with _accounts_db() as db:
        if not reactivate:
            check_can_deactivate(db=db, username=name)
        set_active(db=db, username=name, active=reactivate, actor="cli")
        db.commit()
    typer.echo(f"user '{name}' {'reactivated' if reactivate else 'deactivated'}", err=True)


@user_app.command("list")
def list_command(
    as_json: bool = typer.Option(False, "--json", help="Print {'users': [...]} as JSON."),
) -> None:
    """List the accounts: name, role (analyst, experimenter, admin) and whether active."""
    from study_app.services.account_admin import level_of
    from study_app.services.accounts import list_users

    with _accounts_db() as db:
        users: list[dict[str, Any]] = [
            {
                "username": u.username,
                "role": u.role,
                "admin": u.is_admin,
                "level": level_of(u),
                "active": u.active,
            }
            for u in list_users(db=db)
        ]
    if as_json:
        print_json({"users": users})
        return
    if not users:
        typer.echo(
            "no accounts yet: `study-app user add NAME` makes the first (an admin)", err=True
        )
    width = max((len(u["username"]) for u in users), default=0)
    for user in users:
        role = f"{user['role']} and admin" if user["admin"] else user["role"]
        state = "" if user["active"] else "  (deactivated)"
        typer.echo(f"{user['username']:<{width}}  {role}{state}")


def _move(name: str, to: str | None, *, step: int) -> None:
    """Move an account ``step`` levels along `LEVELS` (or to ``to``), audited as the CLI's."""
    from study_app.services.account_admin import LEVELS, level_of, set_level
    from study_app.services.accounts import AccountError, get_user

    verb = "promote" if step > 0 else "demote"
    with _accounts_db() as db:
        user = get_user(db=db, username=name)
        if user is None:
            raise AccountError(f"no user {name!r}")
        now = LEVELS.index(level_of(user))
        if to is None:
            target = now + step
            if not 0 <= target < len(LEVELS):
                fail(f"'{name}' is {LEVELS[now]} already: nothing to {verb} to")
        elif to not in LEVELS:
            fail(f"--to: unknown level {to!r}; choose one of {', '.join(LEVELS)}")
        else:
            target = LEVELS.index(to)
            if (target - now) * step <= 0:
                other = "demote" if step > 0 else "promote"
                fail(f"'{name}' is {LEVELS[now]}: {verb} --to {to} is no {verb}; use `{other}`")
        set_level(db=db, username=name, level=LEVELS[target], actor="cli")
        db.commit()
    typer.echo(f"user '{name}': {LEVELS[now]} -> {LEVELS[target]}", err=True)


TO_HELP = "analyst (reads), experimenter (runs sessions) or admin (also manages accounts)."


@user_app.command("promote")
def promote_command(
    name: str = typer.Argument(..., help="Login name of the account."),
    to: str | None = typer.Option(None, "--to", help=f"The new level: {TO_HELP} Default: next."),
) -> None:
    """Give an account more rights: analyst -> experimenter -> admin (audited)."""
    _move(name, to, step=+1)


@user_app.command("demote")
def demote_command(
    name: str = typer.Argument(..., help="Login name of the account."),
    to: str | None = typer.Option(None, "--to", help=f"The new level: {TO_HELP} Default: next."),
) -> None:
    """Take rights away: admin -> experimenter -> analyst (never from the last admin)."""
    _move(name, to, step=-1)


def register(app: typer.Typer) -> None:
    app.add_typer(user_app, name="user")
