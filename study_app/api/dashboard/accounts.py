"""The accounts page (admins only): add, reset a password, change the role, (de)activate."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

from fastapi import APIRouter, Form, HTTPException, Request
from fastapi.responses import HTMLResponse, RedirectResponse

from study_app.api._render import flash, keep_form, render
from study_app.api.auth import PageExperimenter, PageUser
from study_app.api.dashboard._forms import back
from study_app.api.deps import DbDep
from study_app.services import account_admin
from study_app.services import accounts as account_service
from study_app.statuses import Role

router = APIRouter(include_in_schema=False)


def _require_admin(user: Any) -> None:
    if not getattr(user, "is_admin", False):
        raise HTTPException(
            status_code=403,
            detail="Only an admin manages the accounts; ask the study's admin "
            "(`study-app user add NAME --admin` makes one).",
        )


@router.get("/accounts", response_class=HTMLResponse)
def accounts_page(request: Request, db: DbDep, user: PageUser) -> HTMLResponse:
    """Every account: add, reset a password, change the role, deactivate (admins only)."""
    _require_admin(user)
    users = account_service.list_users(db=db)
    return render(
        request,
        "accounts.html",
        {"nav": "accounts", "users": users, "roles": [r.value for r in Role]},
    )


@router.post("/accounts/{action}")
def account_form(
    action: str,
    request: Request,
    db: DbDep,
    user: PageExperimenter,
    username: Annotated[str, Form(max_length=80)],
    password: Annotated[str, Form(max_length=200)] = "",
    role: Annotated[str, Form(max_length=20)] = "experimenter",
    admin: Annotated[str, Form(max_length=5)] = "",
) -> RedirectResponse:
    """Add an account, reset its password, change its role or admin right, (de)activate it."""
    _require_admin(user)
    actor = user.username

    def add() -> str:
        created = account_service.create_user(
            db=db, username=username, password=password, role=role, actor=actor
        )
        if admin:
            created.is_admin = True
            db.add(created)
        return f"Account {created.username} added as {created.role}."

    def reset() -> str:
        account_service.set_password(db=db, username=username, password=password, actor=actor)
        return f"Password of {username} reset; their open logins are ended."

    def change_role() -> str:
        account_admin.set_role(db=db, username=username, role=role, actor=actor)
        account_admin.set_admin(db=db, username=username, admin=bool(admin), actor=actor)
        return f"{username} is now {role}{' and admin' if admin else ''}."

    def deactivate() -> str:
        account_admin.check_can_deactivate(db=db, username=username)
        account_service.set_active(db=db, username=username, active=False, actor=actor)
        return f"{username} deactivated: they cannot log in."

    def activate() -> str:
        account_service.set_active(db=db, username=username, active=True, actor=actor)
        return f"{username} can log in again."

    actions: dict[str, Callable[[], str]] = {
        "add": add,
        "reset": reset,
        "role": change_role,
        "deactivate": deactivate,
        "activate": activate,
    }
    if action not in actions:
        raise HTTPException(status_code=404, detail=f"no account action {action!r}")
    try:
        message = actions[action]()
    except account_service.AccountError as exc:
        db.rollback()
        flash(request, str(exc), kind="error")
        if action == "add":
            keep_form(request, "account", {"username": username, "role": role})
        return back("/accounts")
    db.commit()
    flash(request, message, kind="ok")
    return back("/accounts")
