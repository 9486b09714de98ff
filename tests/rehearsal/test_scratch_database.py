"""A rehearsal's scratch database does not wait for the disk at each commit; the study's does."""

from __future__ import annotations

import pytest
from sqlalchemy import text

from study_app.app import create_app
from study_app.db import make_engine
from study_app.settings import Settings

FULL, NORMAL = 2, 1  # SQLite's values of PRAGMA synchronous


def _synchronous(settings: Settings) -> int:
    engine = create_app(settings).state.engine
    with engine.connect() as connection:
        return int(connection.execute(text("PRAGMA synchronous")).scalar_one())


def test_the_study_database_waits_for_the_disk(app_settings: Settings) -> None:
    assert app_settings.sqlite_synchronous == "full"
    assert _synchronous(app_settings) == FULL


def test_a_scratch_database_does_not(app_settings: Settings) -> None:
    scratch = app_settings.model_copy(update={"sqlite_synchronous": "normal"})
    assert _synchronous(scratch) == NORMAL


def test_an_unknown_mode_is_refused(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="full or normal"):
        make_engine(f"sqlite:///{tmp_path}/x.db", sqlite_synchronous="off")  # type: ignore[arg-type]
