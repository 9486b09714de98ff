"""The flags' forms (on Overview, a session's page and Results): resolve with a note, reopen."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Form, Request
from fastapi.responses import RedirectResponse

from study_app.api.auth import PageExperimenter
from study_app.api.dashboard._forms import form_step, local
from study_app.api.deps import DbDep
from study_app.services import flags

router = APIRouter(include_in_schema=False)


@router.post("/flags/resolve")
def resolve_flag_form(
    request: Request,
    db: DbDep,
    user: PageExperimenter,
    key: Annotated[str, Form(max_length=120)],
    note: Annotated[str, Form(max_length=1000)] = "",
    back: Annotated[str, Form(max_length=200)] = "/",
) -> RedirectResponse:
    """Resolve a flag with a note (the data stays; the note says why)."""

    def work() -> Any:
        result = flags.resolve(db=db, key=key, note=note, actor=user.username)
        db.commit()
        return result

    return form_step(request, to=local(back), step=work, success="Flag resolved.")


@router.post("/flags/reopen")
def reopen_flag_form(
    request: Request,
    db: DbDep,
    user: PageExperimenter,
    key: Annotated[str, Form(max_length=120)],
    back: Annotated[str, Form(max_length=200)] = "/",
) -> RedirectResponse:
    """Open a resolved flag again."""

    def work() -> Any:
        result = flags.reopen(db=db, key=key, actor=user.username)
        db.commit()
        return result

    return form_step(request, to=local(back), step=work, success="Flag open again.")
