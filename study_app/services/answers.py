"""A session's questionnaire answers as the experimenter checks them: every item's text, the
value given, when, how long it took, how often it was changed, and each page's quality flags."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlmodel import Session

from study_app.questionnaires.instruments import Language
from study_app.services import questionnaire as questionnaires


@dataclass(frozen=True)
class AnswerRow:
    item_id: str
    text: str  # in English; semantic differentials as "left - right"
    text_asked: str  # in the language the item was shown in when answered
    language: str | None  # that language (None: not answered)
    value: int | None
    answered_at: datetime | None
    seconds: float | None  # time on this item (device clock)
    changes: int
    reverse_keyed: bool


@dataclass(frozen=True)
class AnswerPage:
    instrument: str
    rows: tuple[AnswerRow, ...]
    too_fast: bool
    straightlined: bool
    median_item_s: float | None


@dataclass(frozen=True)
class AnswersView:
    session_id: int
    status: str
    language: str
    points: int
    opened_at: datetime | None
    submitted_at: datetime | None
    pages: tuple[AnswerPage, ...]
    scores: dict[str, float] | None

    @property
    def answered_in(self) -> tuple[str, ...]:
        """The languages the answers were given in, in the order first used."""
        seen = [row.language for page in self.pages for row in page.rows if row.language]
        return tuple(dict.fromkeys(seen))


def answers_view(*, db: Session, session_id: int) -> AnswersView | None:
    """The answers of a session's questionnaire, page by page (None without a questionnaire)."""
    response = questionnaires.response_for_session(db=db, session_id=session_id)
    if response is None or response.id is None:
        return None
    plan = questionnaires.plan_of(db=db, response=response)
    summary = questionnaires.summarize(db=db, response=response)
    by_item = {a.item_id: a for a in questionnaires.answers_of(db=db, response_id=response.id)}
    current: Language = "ja" if response.language == "ja" else "en"
    pages = []
    for page in plan.pages:
        timing = summary.page_timings.get(page.instrument.id)
        flags = summary.page_flags.get(page.instrument.id)
        rows = []
        for item in page.items:
            answer = by_item.get(item.id)
            # each answer in the language it was given in (a participant may switch midway)
            language: Language = _language(answer.language if answer else None, current)
            if item.text is not None:
                text, asked = item.text.en, item.text.get(language)
            else:
                assert item.left is not None and item.right is not None
                text = f"{item.left.en} - {item.right.en}"
                asked = f"{item.left.get(language)} - {item.right.get(language)}"
            rows.append(
                AnswerRow(
                    item_id=item.id,
                    text=text,
                    text_asked=asked,
                    language=language if answer else None,
                    value=answer.value if answer else None,
                    answered_at=answer.answered_at if answer else None,
                    seconds=(timing.item_seconds.get(item.id) if timing else None),
                    changes=answer.changes if answer else 0,
                    reverse_keyed=item.reverse_keyed,
                )
            )
        pages.append(
            AnswerPage(
                instrument=page.instrument.name,
                rows=tuple(rows),
                too_fast=bool(flags and flags.too_fast),
                straightlined=bool(flags and flags.straightlined),
                median_item_s=flags.median_item_s if flags else None,
            )
        )
    return AnswersView(
        session_id=session_id,
        status=str(response.status),
        language=response.language,
        points=plan.points,
        opened_at=response.opened_at,
        submitted_at=response.submitted_at,
        pages=tuple(pages),
        scores=summary.scores,
    )


def _language(stored: str | None, current: Language) -> Language:
    """An answer's language; answers stored before languages were kept per answer have none."""
    if stored == "ja":
        return "ja"
    if stored == "en":
        return "en"
    return current
