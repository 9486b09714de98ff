"""``study-app export --mcap``: one .mcap per task of the study (``services/mcap_export.py``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from study_app.cli._common import EXIT_FAILURE, fail


def export_task_mcaps(
    *, out: Path, database_url: str | None, study_id: int | None, encoding: str = "ros2"
) -> list[Any]:
    """Write ``OUT/mcap/<participant>-session<k>-task<n>.mcap`` for every task with telemetry
    (``encoding``: ros2 or json, ``services.mcap_export.McapEncoding``); returns the (name,
    summary) pairs. Progress goes to stderr."""
    from sqlalchemy.exc import SQLAlchemyError
    from sqlmodel import Session

    from study_app.db import make_engine
    from study_app.services.mcap_export import McapEncoding, export_study_mcaps
    from study_app.services.studies import current_study
    from study_app.settings import get_settings

    url = database_url or get_settings().database_url
    if url.startswith("sqlite:///") and not Path(url.removeprefix("sqlite:///")).is_file():
        fail(
            f"--mcap needs the study's database; there is none at {url.removeprefix('sqlite:///')}"
        )
    engine = make_engine(url)
    try:
        with Session(engine) as db:
            if study_id is None:
                study = current_study(db=db)
                if study is None:
                    fail(f"no study in the database at {url}; run 'study-app db init' first")
                study_id = study.id
            assert study_id is not None
            written = export_study_mcaps(
                db=db, study_id=study_id, out_dir=out / "mcap", encoding=McapEncoding(encoding)
            )
    except SQLAlchemyError as exc:
        fail(f"cannot read the database at {url}: {exc}", code=EXIT_FAILURE)
    except OSError as exc:
        fail(f"cannot write to {out / 'mcap'}: {exc}", code=EXIT_FAILURE)
    finally:
        engine.dispose()
    typer.echo(
        f"{len(written)} task telemetry files (.mcap, {encoding} messages) in {out / 'mcap'}",
        err=True,
    )
    return written
