"""Dependencies as ``Annotated`` aliases, so handlers read like sentences."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, HTTPException, Request
from sqlmodel import Session

from study_app.db import get_db
from study_app.models import Study
from study_app.services.studies import current_study
from study_app.settings import Settings

DbDep = Annotated[Session, Depends(get_db)]
# The same session, closed as soon as the handler returns instead of after the response is
# sent: its pooled connection goes back at once. For the tablets' hot routes - under a burst
# of pages opening, sessions kept open while their responses went out held every connection
# and the next requests timed out on the pool (benchmarks/load_answers.py). Not the default:
# a handler whose response still reads the session after it returns (a StreamingResponse over
# a query, an ORM object serialised by its response_model) needs the session open until then.
HandlerDbDep = Annotated[Session, Depends(get_db, scope="function")]


def get_app_settings(request: Request) -> Settings:
    settings: Settings = request.app.state.settings
    return settings


SettingsDep = Annotated[Settings, Depends(get_app_settings)]


def get_current_study(db: DbDep) -> Study:
    study = current_study(db=db)
    if study is None:
        raise HTTPException(status_code=503, detail="no study is loaded; run 'study-app db init'")
    return study


StudyDep = Annotated[Study, Depends(get_current_study)]
