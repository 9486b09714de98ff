"""Between groups stored per participant; a replacement joins the excluded participant's group."""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterator

import pytest
from sqlmodel import Session

from study_app.db import make_engine
from study_app.design import load_protocol
from study_app.resources import protocols_dir
from study_app.services import participants as participant_service
from study_app.services.studies import ensure_study

BETWEEN = protocols_dir() / "examples" / "step_distance_between.toml"


@pytest.fixture
def between_db(database_url: str) -> Iterator[Session]:
    engine = make_engine(database_url)
    with Session(engine) as db:
        ensure_study(db=db, loaded=load_protocol(BETWEEN))
        db.commit()
        yield db
    engine.dispose()


def test_groups_are_balanced_and_sessions_carry_every_factor(between_db: Session) -> None:
    from study_app.services.studies import current_study

    db = between_db
    study = current_study(db=db)
    assert study is not None
    enrolled = [participant_service.enrol(db=db, study=study, code=f"P{i:02d}") for i in range(8)]
    db.commit()
    assert Counter(p.group_levels["step_distance"] for p in enrolled) == {"far": 4, "near": 4}
    for participant in enrolled:
        db.refresh(participant)
        sessions = participant_service.sessions_of(db=db, participant_id=participant.id or 0)
        assert [s.condition_label for s in sessions] == participant.condition_order
        for session in sessions:
            assert session.condition_levels == {
                "step_distance": participant.group_levels["step_distance"],
                "rotation": session.condition_label.removeprefix("rotation="),
            }


def test_a_replacement_keeps_the_group_and_order_of_the_excluded(between_db: Session) -> None:
    from study_app.services.studies import current_study

    db = between_db
    study = current_study(db=db)
    assert study is not None
    enrolled = [participant_service.enrol(db=db, study=study, code=f"P{i:02d}") for i in range(3)]
    db.commit()
    lost = enrolled[1]
    participant_service.exclude(db=db, participant_id=lost.id or 0, reason="sensor dropout")
    db.commit()
    replacement = participant_service.enrol(db=db, study=study, code="P10")
    db.commit()
    assert replacement.group_levels == lost.group_levels
    assert replacement.condition_order == lost.condition_order
    assert replacement.order_slot == lost.order_slot
