"""The participant questionnaire API: happy path, every bad input, nothing stored on errors."""

from __future__ import annotations

from typing import Any

import pytest
from sqlmodel import Session, select

from study_app.models import AuditEvent, ItemAnswer, QuestionnaireResponse
from tests.questionnaires.conftest import Link

PAPER_ITEM_IDS = [
    "warmth_feeling",
    "warmth_happy",
    "warmth_organic",
    "warmth_compassionate",
    "warmth_social",
    "warmth_emotional",
    "likeability_dislike_like",
    "likeability_unfriendly_friendly",
    "likeability_unkind_kind",
    "likeability_unpleasant_pleasant",
    "likeability_awful_nice",
]


def _answers(db: Session) -> list[ItemAnswer]:
    db.expire_all()
    return list(db.exec(select(ItemAnswer)))


def _response(db: Session, token: str) -> QuestionnaireResponse:
    db.expire_all()
    return db.exec(select(QuestionnaireResponse).where(QuestionnaireResponse.token == token)).one()


def _answer(client: Any, token: str, item_id: str, value: Any, **extra: Any) -> Any:
    return client.post(
        f"/api/q/{token}/answers", json={"item_id": item_id, "value": value, **extra}
    )


def _answer_all(client: Any, token: str, value: int = 5) -> None:
    for k, item_id in enumerate(PAPER_ITEM_IDS):
        response = _answer(client, token, item_id, value, elapsed_ms=2000 * (k + 1))
        assert response.status_code == 200, response.text


def test_page_lists_the_paper_items_in_a_seeded_order(client: Any, links: list[Link]) -> None:
    page = client.get(f"/q/{links[0].token}")
    assert page.status_code == 200
    assert page.headers["cache-control"] == "no-store"
    html = page.text
    positions = [html.index(f'id="item-{item_id}"') for item_id in PAPER_ITEM_IDS]
    assert len(positions) == 11
    warmth_order = sorted(PAPER_ITEM_IDS[:6], key=lambda i: html.index(f'id="item-{i}"'))
    assert warmth_order != PAPER_ITEM_IDS[:6]  # shuffled (seed 1234)...
    again = client.get(f"/q/{links[0].token}").text
    assert sorted(PAPER_ITEM_IDS[:6], key=lambda i: again.index(f'id="item-{i}"')) == warmth_order
    assert max(positions[:6]) < min(positions[6:])  # ...within its page: RoSAS, then Godspeed
    assert html.count('type="radio"') == 11 * 7
    assert "<fieldset" in html and "<legend" in html
    assert 'lang="ja"' in html  # the protocol's first language


def test_language_switch(client: Any, links: list[Link]) -> None:
    english = client.get(f"/q/{links[0].token}?lang=en").text
    assert "Definitely associated" in english and "Dislike" in english
    assert 'lang="en"' in english
    japanese = client.get(f"/q/{links[0].token}?lang=ja").text
    assert "好き" in japanese and "はっきりと結びつく" in japanese


def test_opening_does_not_use_the_link_up(client: Any, links: list[Link], app_db: Session) -> None:
    token = links[0].token
    for lang in ("en", "ja", None):  # a preview, a prefetch: GETs change nothing
        assert client.get(f"/q/{token}" + (f"?lang={lang}" if lang else "")).status_code == 200
    response = _response(app_db, token)
    assert response.opened_at is None and response.language == "ja"
    opened = client.post(f"/api/q/{token}/open", json={"language": "en"}).json()
    assert opened["language"] == "en" and opened["opened_at"] is not None
    again = client.post(f"/api/q/{token}/open", json={}).json()
    assert again["opened_at"] == opened["opened_at"]  # the first opening counts
    app_db.expire_all()
    response = _response(app_db, token)
    assert response.status == "open" and response.language == "en"
    assert _answer(client, token, "warmth_happy", 3).status_code == 200
    assert client.get(f"/api/q/{token}").json()["answers"] == {"warmth_happy": 3}


def test_answers_are_saved_changed_and_restored(
    client: Any, links: list[Link], app_db: Session
) -> None:
    token = links[0].token
    assert _answer(client, token, "warmth_happy", 3, elapsed_ms=1500).json()["changes"] == 0
    changed = _answer(client, token, "warmth_happy", 6, elapsed_ms=2500).json()
    assert changed == {
        "item_id": "warmth_happy",
        "value": 6,
        "changes": 1,
        "saved": True,
        "kept": True,
        "seq": 2,
    }
    state = client.get(f"/api/q/{token}").json()
    assert state["answers"] == {"warmth_happy": 6}
    assert state["seq"] == 2
    assert state["status"] == "open" and state["points"] == 7 and state["n_items"] == 11
    html = client.get(f"/q/{token}").text
    assert 'name="warmth_happy" value="6" required checked' in html
    [stored] = _answers(app_db)
    assert (stored.instrument_id, stored.subscale_id, stored.elapsed_ms) == (
        "rosas",
        "warmth",
        2500,
    )


def test_submit_then_thank_you_and_no_more_changes(
    client: Any, links: list[Link], app_db: Session
) -> None:
    token = links[0].token
    _answer_all(client, token)
    first = client.post(f"/api/q/{token}/submit", json={"token": token})
    assert first.status_code == 200 and first.json() == {"status": "submitted"}
    response = _response(app_db, token)
    submitted_at = response.submitted_at
    assert response.status == "submitted" and submitted_at is not None

    second = client.post(f"/api/q/{token}/submit", json={})
    assert second.status_code == 409 and "already submitted" in second.json()["detail"]
    # whoever holds the link after the submit reads the status, not the answers
    state = client.get(f"/api/q/{token}").json()
    assert state["status"] == "submitted" and state["answers"] == {}
    late = _answer(client, token, "warmth_happy", 1)
    assert late.status_code == 409
    response = _response(app_db, token)
    assert response.submitted_at == submitted_at
    assert {a.value for a in _answers(app_db)} == {5}
    submits = app_db.exec(
        select(AuditEvent).where(AuditEvent.action == "questionnaire.submit")
    ).all()
    assert len(submits) == 1

    page = client.get(f"/q/{token}")
    assert page.status_code == 200
    assert 'id="thanks"' in page.text and 'type="radio"' not in page.text


BAD_ANSWERS = [
    ({"item_id": "warmth_happy", "value": 8}, 422, "outside the scale 1..7"),
    ({"item_id": "warmth_happy", "value": 0}, 422, "outside the scale 1..7"),
    ({"item_id": "warmth_happy", "value": 3.5}, 422, "value"),
    ({"item_id": "warmth_happy", "value": "3"}, 422, "value"),
    ({"item_id": "warmth_happy", "value": True}, 422, "value"),
    ({"item_id": "warmth_happy"}, 422, "value"),
    ({"item_id": "nonexistent_item", "value": 3}, 422, "'nonexistent_item' is not part"),
    # a real item, but not one this protocol asks (competence is not in the paper's set)
    ({"item_id": "competence_capable", "value": 3}, 422, "'competence_capable' is not part"),
    ({"item_id": "warmth_happy", "value": 3, "elapsed_ms": -5}, 422, "elapsed_ms"),
    ({"item_id": "warmth_happy", "value": 3, "extra": 1}, 422, "extra"),
]


@pytest.mark.parametrize(("body", "status", "message"), BAD_ANSWERS)
def test_bad_answers_are_rejected_and_nothing_stored(
    client: Any, links: list[Link], app_db: Session, body: dict[str, Any], status: int, message: str
) -> None:
    response = client.post(f"/api/q/{links[0].token}/answers", json=body)
    assert response.status_code == status
    assert message in response.json()["detail"]
    assert _answers(app_db) == []


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"{not json", "not JSON"),
        (b"", "empty"),
        (b"[1, 2]", "JSON object"),
        (b"\xff\xfe", "not JSON"),
    ],
)
def test_non_json_bodies_are_rejected(
    client: Any, links: list[Link], app_db: Session, content: bytes, message: str
) -> None:
    for path in ("answers", "submit"):
        response = client.post(
            f"/api/q/{links[0].token}/{path}",
            content=content,
            headers={"Content-Type": "application/json"},
        )
        assert response.status_code in (400, 422), response.text
        assert message in response.json()["detail"]
    assert _answers(app_db) == []
    assert _response(app_db, links[0].token).status == "open"


def test_token_of_another_participant_is_refused(
    client: Any, links: list[Link], app_db: Session
) -> None:
    mine, other = links[0].token, links[1].token
    response = client.post(
        f"/api/q/{mine}/answers", json={"item_id": "warmth_happy", "value": 3, "token": other}
    )
    assert response.status_code == 403
    assert "another questionnaire" in response.json()["detail"]
    submit = client.post(f"/api/q/{mine}/submit", json={"token": other})
    assert submit.status_code == 403
    assert _answers(app_db) == []
    # each token only ever touches its own questionnaire
    assert _answer(client, other, "warmth_happy", 2).status_code == 200
    assert client.get(f"/api/q/{mine}").json()["answers"] == {}
    assert client.get(f"/api/q/{other}").json()["answers"] == {"warmth_happy": 2}


def test_incomplete_submit_names_the_missing_items(
    client: Any, links: list[Link], app_db: Session
) -> None:
    token = links[0].token
    _answer(client, token, "warmth_happy", 3)
    response = client.post(f"/api/q/{token}/submit", json={})
    assert response.status_code == 422
    detail = response.json()["detail"]
    assert "unanswered" in detail and "likeability_awful_nice" in detail
    assert "warmth_happy" not in detail
    assert _response(app_db, token).status == "open"


@pytest.mark.parametrize("token", ["made-up-token", "x" * 43, "A" * 200])
def test_unknown_tokens_get_a_bare_404(client: Any, links: list[Link], token: str) -> None:
    unknown_route = client.get("/no/such/route")
    for response in (
        client.get(f"/q/{token}"),
        client.get(f"/api/q/{token}"),
        client.post(f"/api/q/{token}/answers", json={"item_id": "warmth_happy", "value": 3}),
        client.post(f"/api/q/{token}/submit", json={}),
        client.post(f"/api/q/{token}/open", json={}),
    ):
        assert response.status_code == 404
        assert "questionnaire" not in response.text.lower()
    assert client.get(f"/api/q/{token}").json() == unknown_route.json()
    # A body that is not JSON is refused at the edge, before any token is looked up: the
    # answer is the same for a real link, so it tells nothing about the token either.
    made_up = client.post(f"/api/q/{token}/answers", content=b"not json")
    real = client.post(f"/api/q/{links[0].token}/answers", content=b"not json")
    assert made_up.status_code == real.status_code == 400
    assert made_up.json() == real.json()


def test_withdrawn_link_gets_404(client: Any, links: list[Link], app_db: Session) -> None:
    from study_app.services import participants

    participants.exclude(db=app_db, participant_id=links[0].participant_id, reason="sensor fault")
    app_db.commit()
    assert client.get(f"/q/{links[0].token}").status_code == 404
    assert _answer(client, links[0].token, "warmth_happy", 3).status_code == 404
    assert client.get(f"/q/{links[1].token}").status_code == 200


def test_tokens_are_long_and_random(links: list[Link]) -> None:
    assert len({link.token for link in links}) == 2
    # token_urlsafe(32): 32 random bytes = 256 bits, 43 URL-safe characters
    assert all(len(link.token) >= 43 for link in links)


def test_each_answer_keeps_the_language_it_was_given_in(
    client: Any, links: list[Link], app_db: Session
) -> None:
    """Issue 22: items answered on the Japanese page before a switch to English were recorded
    as English (the response's last language was all that was kept)."""
    from study_app.services.answers import answers_view
    from study_app.services.dataset import load_study_dataset
    from study_app.services.studies import current_study

    token, session_id = links[0].token, links[0].session_id
    assert client.post(f"/api/q/{token}/open", json={"language": "ja"}).status_code == 200
    for item_id in PAPER_ITEM_IDS[:4]:  # the Japanese page (its language is not sent)
        assert _answer(client, token, item_id, 2).status_code == 200
    assert client.post(f"/api/q/{token}/open", json={"language": "en"}).json()["language"] == "en"
    # a Japanese answer queued offline, sent by the English page after the switch
    assert _answer(client, token, PAPER_ITEM_IDS[4], 2, language="ja").status_code == 200
    refused = _answer(client, token, PAPER_ITEM_IDS[5], 2, language="de")
    assert refused.status_code == 422 and "language" in refused.text
    for item_id in PAPER_ITEM_IDS[5:]:
        assert _answer(client, token, item_id, 6, language="en").status_code == 200
    # the same value again in English keeps its Japanese reading; a changed one is English
    assert _answer(client, token, PAPER_ITEM_IDS[0], 2, language="en").status_code == 200
    assert _answer(client, token, PAPER_ITEM_IDS[1], 3, language="en").status_code == 200

    expected = {item_id: "ja" for item_id in PAPER_ITEM_IDS[:5]}
    expected.update({item_id: "en" for item_id in PAPER_ITEM_IDS[5:]})
    expected[PAPER_ITEM_IDS[1]] = "en"
    assert {a.item_id: a.language for a in _answers(app_db)} == expected
    assert client.post(f"/api/q/{token}/submit", json={}).status_code == 200

    app_db.expire_all()
    study = current_study(db=app_db)
    assert study is not None and study.id is not None
    items = load_study_dataset(db=app_db, study_id=study.id).items
    assert dict(zip(items["item_id"], items["language"], strict=True)) == expected
    view = answers_view(db=app_db, session_id=session_id)
    assert view is not None and view.language == "en" and view.answered_in == ("ja", "en")
    rows = {row.item_id: row for page in view.pages for row in page.rows}
    assert rows[PAPER_ITEM_IDS[0]].language == "ja"
    assert rows[PAPER_ITEM_IDS[0]].text_asked != rows[PAPER_ITEM_IDS[0]].text  # read in Japanese
    assert rows[PAPER_ITEM_IDS[6]].text_asked == rows[PAPER_ITEM_IDS[6]].text
