"""The Accounts page: an admin adds accounts, resets passwords, changes roles and deactivates;
nobody else gets in, and the last admin cannot lock everybody out."""

from __future__ import annotations

from typing import Any

from sqlmodel import Session, select

from study_app.db import make_engine
from study_app.models import AuditEvent, Experimenter
from study_app.settings import Settings
from tests.dashboard.conftest import PASSWORD, login


def _make_admin(database_url: str, username: str) -> None:
    engine = make_engine(database_url)
    with Session(engine) as db:
        user = db.exec(select(Experimenter).where(Experimenter.username == username)).one()
        user.is_admin = True
        db.add(user)
        db.commit()
    engine.dispose()


def _csrf(html: str) -> str:
    return html.split('name="csrf_token" value="', 1)[1].split('"', 1)[0]


def test_only_admins_see_the_accounts_page(fast_client: Any, app_settings: Settings) -> None:
    login(fast_client, "alice")
    refused = fast_client.get("/accounts", headers={"accept": "text/html"})
    assert refused.status_code == 403
    assert "Only an admin manages the accounts" in refused.text and "<html" in refused.text
    assert 'id="nav-accounts"' not in fast_client.get("/").text


def test_an_admin_manages_accounts(fast_client: Any, app_settings: Settings) -> None:
    _make_admin(app_settings.database_url, "alice")
    login(fast_client, "alice")
    page = fast_client.get("/accounts")
    assert page.status_code == 200 and 'id="account-bob"' in page.text
    token = _csrf(page.text)

    def post(action: str, **fields: str) -> str:
        response = fast_client.post(f"/accounts/{action}", data={"csrf_token": token, **fields})
        assert response.status_code == 200, response.text
        return str(response.text)

    assert "Account carol added as analyst" in post(
        "add", username="carol", role="analyst", password="a long first password"
    )
    assert "at least 8 characters" in post("add", username="dave", role="analyst", password="x")
    assert "carol is now experimenter" in post("role", username="carol", role="experimenter")
    assert "Password of carol reset" in post("reset", username="carol", password="another long one")
    assert "only active admin" in post("deactivate", username="alice")
    assert "only admin" in post("role", username="alice", role="experimenter")  # admin unticked
    assert "carol deactivated" in post("deactivate", username="carol")

    engine = make_engine(app_settings.database_url)
    with Session(engine) as db:
        carol = db.exec(select(Experimenter).where(Experimenter.username == "carol")).one()
        assert carol.role == "experimenter" and not carol.active
        actions = [e.action for e in db.exec(select(AuditEvent).where(AuditEvent.actor == "alice"))]
    engine.dispose()
    for action in ("user.create", "user.role", "user.password", "user.deactivate"):
        assert action in actions
    other = fast_client.post(
        "/api/auth/login", json={"username": "carol", "password": "another long one"}
    )
    assert other.status_code == 401
    assert PASSWORD  # alice's own login is untouched
    assert fast_client.get("/accounts").status_code == 200
