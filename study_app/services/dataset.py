"""From the study database to the tidy tables the analysis reads (`analysis.StudyDataset`).

Included: every participant not excluded who submitted at least one questionnaire (the ANOVA
drops the incomplete ones listwise, and says so). Excluded participants are listed with their
reasons. Scores are recomputed from the item-level answers, so a result always traces back to
the answers and to the protocol (its SHA-256 travels with the dataset).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import pandas as pd
from sqlmodel import Session, col, select

from analysis.dataset import (
    CROSSING_KEY_COLUMNS,
    ITEM_COLUMNS,
    ITEM_TEXT_COLUMNS,
    NOTE_COLUMNS,
    SESSION_COLUMNS,
    StudyDataset,
    condition_label,
)
from study_app.models import (
    AuditEvent,
    CrossingMetrics,
    InterviewNote,
    ItemAnswer,
    Participant,
    QuestionnaireResponse,
    Study,
    StudySession,
    Task,
)
from study_app.questionnaires.instruments import item_index, select_items
from study_app.questionnaires.scoring import subscale_scores
from study_app.services.studies import protocol_of
from study_app.statuses import SessionStatus


class DatasetError(ValueError):
    """The study cannot be turned into a dataset (e.g. it does not exist)."""


def _frame(rows: list[dict[str, Any]], columns: tuple[str, ...]) -> pd.DataFrame:
    if not rows:
        return pd.DataFrame({name: pd.Series(dtype=object) for name in columns})
    return pd.DataFrame(rows)


def _item_texts(study: Study) -> pd.DataFrame:
    protocol = protocol_of(study)
    rows = []
    for choice in protocol.questionnaire.instruments:
        for item in select_items(instruments=[choice.id], subscales=list(choice.subscales)):
            if item.text is not None:
                text, low, high = item.text.en, "", ""
            else:
                assert item.left is not None and item.right is not None
                text = f"{item.left.en} - {item.right.en}"
                low, high = item.left.en, item.right.en
            rows.append(
                {
                    "instrument": choice.id,
                    "subscale": item.subscale,
                    "item_id": item.id,
                    "text": text,
                    "reverse_keyed": item.reverse_keyed,
                    "low_anchor": low,
                    "high_anchor": high,
                }
            )
    return _frame(rows, ITEM_TEXT_COLUMNS)


def _when(value: Any) -> str:
    return value.isoformat() if value is not None else ""


def _session_rows(
    db: Session,
    sessions: list[StudySession],
    included: dict[Any, Participant],
    factor_ids: list[str],
) -> pd.DataFrame:
    """When each included participant had each condition (for the order / period check), and
    for the exports: the session's status, start and end, who ran it, the questionnaire's
    language and when it was submitted."""
    session_ids = [s.id for s in sessions]
    experimenter = {
        e.target_id: e.actor
        for e in db.exec(
            select(AuditEvent)
            .where(
                AuditEvent.action == "session.start",
                AuditEvent.target_type == "study_session",
                col(AuditEvent.target_id).in_(session_ids),
            )
            .order_by(col(AuditEvent.id))
        )
    }
    responses = {
        r.session_id: r
        for r in db.exec(
            select(QuestionnaireResponse).where(
                col(QuestionnaireResponse.session_id).in_(session_ids)
            )
        )
    }
    rows = []
    for s in sessions:
        response = responses.get(s.id or 0)
        rows.append(
            {
                "participant": included[s.participant_id].code,
                "session_position": s.position,
                "condition": condition_label({f: s.condition_levels[f] for f in factor_ids}),
                "status": str(s.status),
                "started_at": _when(s.started_at),
                "ended_at": _when(s.ended_at),
                "experimenter": experimenter.get(s.id, ""),
                "questionnaire_language": response.language if response else "",
                "questionnaire_submitted_at": _when(response.submitted_at if response else None),
            }
        )
    return _frame(rows, SESSION_COLUMNS)


ROSTER_COLUMNS = (
    "participant",
    "status",
    "age",
    "gender",
    "order",
    "conditions",
    "enrolled_at",
    "consent_version",
    "consented_at",
    "completed_at",
    "excluded_at",
    "exclusion_reason",
    "withdrawn_at",
    "withdrawal_data",
)
FLAG_COLUMNS = (
    "participant",
    "session",
    "condition",
    "task",
    "kind",
    "reason",
    "state",
    "note",
    "reviewed_by",
    "reviewed_at",
)


def _roster(participants: list[Participant]) -> pd.DataFrame:
    """Everybody enrolled, with demographics, consent and what became of them."""
    rows = [
        {
            "participant": p.code,
            "status": str(p.status),
            "age": p.age if p.age is not None else "",
            "gender": p.gender or "",
            "order": p.order_index + 1,
            "conditions": " > ".join(p.condition_order),
            "enrolled_at": _when(p.created_at),
            "consent_version": p.consent_version or "",
            "consented_at": _when(p.consented_at),
            "completed_at": _when(p.completed_at),
            "excluded_at": _when(p.excluded_at),
            "exclusion_reason": p.exclusion_reason or "",
            "withdrawn_at": _when(p.withdrawn_at),
            "withdrawal_data": str(p.withdrawal_data or ""),
        }
        for p in participants
    ]
    return _frame(rows, ROSTER_COLUMNS)


def _flag_rows(db: Session, study_id: int, label_of: dict[int, str]) -> pd.DataFrame:
    from study_app.services.flags import flags_of_study

    rows = [
        {
            "participant": f.participant_code,
            "session": f.position,
            "condition": label_of.get(f.session_id, ""),
            "task": f.task_number if f.task_number is not None else "",
            "kind": f.kind,
            "reason": f.reason,
            "state": str(f.state),
            "note": f.note or "",
            "reviewed_by": f.reviewed_by or "",
            "reviewed_at": _when(f.reviewed_at),
        }
        for f in flags_of_study(db=db, study_id=study_id)
    ]
    return _frame(rows, FLAG_COLUMNS)


def load_study_dataset(*, db: Session, study_id: int) -> StudyDataset:
    """Every table of study ``study_id`` for reports and exports."""
    study = db.get(Study, study_id)
    if study is None:
        raise DatasetError(f"no study with id {study_id}")
    protocol = protocol_of(study)
    points = protocol.questionnaire.scale_points
    factor_ids = [factor.id for factor in protocol.factors]
    # The condition is the cell of the within factors; a between factor is a column of its own.
    within_ids = [factor.id for factor in protocol.within_factors]
    items_by_id = item_index()

    participants = list(
        db.exec(
            select(Participant)
            .where(Participant.study_id == study_id)
            .order_by(col(Participant.enrolment_index))
        )
    )
    excluded_rows = [
        {"participant": p.code, "reason": p.exclusion_reason or ""}
        for p in participants
        if p.status == "excluded"
    ]
    included = {p.id: p for p in participants if p.status != "excluded"}

    score_rows: list[dict[str, Any]] = []
    item_rows: list[dict[str, Any]] = []
    crossing_rows: list[dict[str, Any]] = []
    note_rows: list[dict[str, Any]] = []
    sessions = list(
        db.exec(
            select(StudySession)
            .where(col(StudySession.participant_id).in_(list(included)))
            .order_by(col(StudySession.participant_id), col(StudySession.position))
        )
    )
    # One query per table for the whole study, not a handful per session.
    session_ids = [s.id for s in sessions]
    submitted = {
        r.session_id: r
        for r in db.exec(
            select(QuestionnaireResponse).where(
                col(QuestionnaireResponse.session_id).in_(session_ids),
                QuestionnaireResponse.status == "submitted",
            )
        )
    }
    answers_of: dict[int, list[ItemAnswer]] = defaultdict(list)
    response_ids = [r.id for r in submitted.values()]
    for answer in db.exec(
        select(ItemAnswer)
        .where(col(ItemAnswer.response_id).in_(response_ids))
        .order_by(col(ItemAnswer.id))
    ):
        answers_of[answer.response_id].append(answer)
    tasks_of: dict[int, list[Task]] = defaultdict(list)
    for task in db.exec(
        select(Task).where(col(Task.session_id).in_(session_ids)).order_by(col(Task.number))
    ):
        tasks_of[task.session_id].append(task)
    task_ids = [t.id for tasks in tasks_of.values() for t in tasks]
    metrics_of = {
        m.task_id: m
        for m in db.exec(select(CrossingMetrics).where(col(CrossingMetrics.task_id).in_(task_ids)))
    }

    for session in sessions:
        participant = included[session.participant_id]
        levels = {factor: session.condition_levels[factor] for factor in factor_ids}
        label = condition_label({factor: levels[factor] for factor in within_ids})
        # An aborted attempt's answers are not analysed: its rerun (a new attempt of the same
        # position and condition) is the one that counts.
        response = (
            submitted.get(session.id)  # type: ignore[arg-type]
            if session.status != SessionStatus.ABORTED
            else None
        )
        if response is not None:
            answers = answers_of[response.id]  # type: ignore[index]
            for answer in answers:
                item_rows.append(
                    {
                        "participant": participant.code,
                        "session_position": session.position,
                        "condition": label,
                        "instrument": answer.instrument_id,
                        "subscale": answer.subscale_id,
                        "item_id": answer.item_id,
                        "value": answer.value,
                        "reverse_keyed": items_by_id[answer.item_id].reverse_keyed,
                        "answered_at": answer.answered_at.isoformat(),
                        # the item's own: a participant may switch languages midway
                        "language": answer.language or response.language,
                    }
                )
            scores = subscale_scores(
                answers={a.item_id: a.value for a in answers},
                items=[items_by_id[a.item_id] for a in answers],
                points=points,
            )
            for measure in protocol.measures:
                score_rows.append(
                    {
                        "participant": participant.code,
                        **levels,
                        "condition": label,
                        "measure": measure,
                        "score": scores.get(measure, float("nan")),
                    }
                )
        for task in tasks_of[session.id]:  # type: ignore[index]
            record = metrics_of.get(task.id)  # type: ignore[arg-type]
            if record is None:
                continue
            scalars = {
                key: value
                for key, value in record.metrics.items()
                if isinstance(value, (int, float, str, bool)) or value is None
            }
            crossing_rows.append(
                {
                    "participant": participant.code,
                    "session": session.position,
                    "condition": label,
                    "task": task.number,
                    "aisle": task.aisle,
                    "condition_shown": task.condition_shown,
                    "flag_reason": task.flag_reason or "",
                    **{k: v for k, v in scalars.items() if k != "condition"},
                }
            )

    notes = db.exec(
        select(InterviewNote)
        .where(col(InterviewNote.participant_id).in_(list(included)))
        .order_by(col(InterviewNote.participant_id), col(InterviewNote.created_at))
    )
    position_of = {s.id: s.position for s in sessions}
    label_of = {
        s.id or 0: condition_label({f: s.condition_levels[f] for f in within_ids}) for s in sessions
    }
    for note in notes:
        session_ref: int | str = (
            position_of.get(note.session_id, "") if note.session_id is not None else "final"
        )
        note_rows.append(
            {
                "participant": included[note.participant_id].code,
                "session": session_ref,
                "condition": label_of.get(note.session_id, "") if note.session_id else "",
                "text": note.text,
                "author": note.author or "",
                "written_at": _when(note.updated_at),
            }
        )

    score_columns = ("participant", *factor_ids, "condition", "measure", "score")
    return StudyDataset(
        scores=_frame(score_rows, score_columns),
        factors={factor.id: list(factor.levels) for factor in protocol.within_factors},
        between={factor.id: list(factor.levels) for factor in protocol.between_factors},
        protocol_hash=study.protocol_sha256,
        protocol_name=study.name,
        scale_points=points,
        items=_frame(item_rows, ITEM_COLUMNS),
        crossings=_frame(crossing_rows, CROSSING_KEY_COLUMNS),
        notes=_frame(note_rows, NOTE_COLUMNS),
        excluded=_frame(excluded_rows, ("participant", "reason")),
        item_texts=_item_texts(study),
        measure_labels={"warmth": "Warmth (RoSAS)", "likeability": "Likeability (Godspeed)"},
        source=f"database study '{study.name}'",
        sessions=_session_rows(db, sessions, included, within_ids),
        roster=_roster(participants),
        flags=_flag_rows(db, study_id, label_of),
        predictions=tuple(protocol.predictions),
        correction=protocol.analysis.correction,
    )
