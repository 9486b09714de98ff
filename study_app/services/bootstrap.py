"""Bring a database to the point the app can serve it: migrated, with a study loaded."""

from __future__ import annotations

from pathlib import Path

from sqlmodel import Session

from study_app.db import make_engine
from study_app.migrate import upgrade
from study_app.models import Study
from study_app.protocol import load_protocol
from study_app.services.studies import current_study, ensure_study


def prepare_database(
    *, database_url: str, protocol_path: Path, keep_existing_study: bool = False
) -> Study:
    """Migrate ``database_url`` to head and load the protocol at ``protocol_path`` if needed.

    ``keep_existing_study``: nobody named a protocol (the bundled one is only the default), so
    a database that already holds a study serves that study with the protocol text it stored
    when it began - a new version of the package whose bundled protocol changed (a new key, a
    comment) must not lock a lab out of its running study.
    """
    loaded = load_protocol(protocol_path)  # refuse a bad file before touching the database
    upgrade(database_url)
    engine = make_engine(database_url)
    try:
        with Session(engine) as db:
            existing = current_study(db=db) if keep_existing_study else None
            study = existing if existing is not None else ensure_study(db=db, loaded=loaded)
            db.commit()
            db.refresh(study)
            return study
    finally:
        engine.dispose()
