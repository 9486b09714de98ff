"""Accounts, login and roles: argon2 hashes, signed cookie sessions, CSRF, analysts read only."""

from __future__ import annotations

import re

import pytest
from sqlmodel import Session, select
from typer.testing import CliRunner

from study_app.models import Experimenter
from study_app.services import accounts
from tests.dashboard.conftest import PASSWORD, login


def test_passwords_are_stored_as_argon2id_hashes(sqlite_db: Session) -> None:
    user = accounts.create_user(
        db=sqlite_db, username="carol", password="s3cret-enough", role="experimenter"
    )
    assert user.password_hash.startswith("$argon2id$")
    assert "s3cret-enough" not in user.password_hash
    assert accounts.authenticate(db=sqlite_db, username="carol", password="s3cret-enough")
    assert accounts.authenticate(db=sqlite_db, username="carol", password="wrong-password") is None
    assert accounts.authenticate(db=sqlite_db, username="nobody", password="s3cret-enough") is None


@pytest.mark.parametrize(
    ("username", "password", "role", "message"),
    [
        ("dave", "short", "experimenter", "at least 8"),
        ("dave", "long enough", "admin", "unknown role"),
        ("no spaces", "long enough", "analyst", "invalid username"),
    ],
)
def test_bad_accounts_are_refused(
    sqlite_db: Session, username: str, password: str, role: str, message: str
) -> None:
    with pytest.raises(accounts.AccountError, match=message):
        accounts.create_user(db=sqlite_db, username=username, password=password, role=role)


def test_deactivated_users_cannot_log_in(sqlite_db: Session) -> None:
    accounts.create_user(db=sqlite_db, username="erin", password="password-1", role="analyst")
    accounts.set_active(db=sqlite_db, username="erin", active=False)
    assert accounts.authenticate(db=sqlite_db, username="erin", password="password-1") is None


def test_cli_adds_a_user_from_stdin(app_settings, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from study_app.cli.main import app
    from study_app.settings import get_settings

    monkeypatch.setenv("STUDY_APP_DATABASE_URL", app_settings.database_url)
    get_settings.cache_clear()
    try:
        runner = CliRunner()
        result = runner.invoke(
            app,
            ["user", "add", "frank", "--role", "analyst", "--password-stdin", "--json"],
            input="frank-password\n",
        )
        assert result.exit_code == 0, result.output
        assert '"role": "analyst"' in result.stdout
        again = runner.invoke(
            app, ["user", "add", "frank", "--password-stdin"], input="frank-password\n"
        )
        assert again.exit_code == 2
        assert "already exists" in again.output
        bad_role = runner.invoke(app, ["user", "add", "gina", "--role", "boss", "--password-stdin"])
        assert bad_role.exit_code == 2
        assert "--role" in bad_role.output
        listed = runner.invoke(app, ["user", "list", "--json"])
        assert '"frank"' in listed.stdout
    finally:
        get_settings.cache_clear()


def test_cli_changes_passwords_and_deactivates(app_settings, monkeypatch, tmp_path) -> None:  # type: ignore[no-untyped-def]
    from study_app.cli.main import app
    from study_app.settings import get_settings

    monkeypatch.setenv("STUDY_APP_DATABASE_URL", app_settings.database_url)
    get_settings.cache_clear()
    try:
        runner = CliRunner()
        # The first account is the admin, which cannot be deactivated while it is the only one.
        runner.invoke(app, ["user", "add", "ivy", "--password-stdin"], input="ivy-pass-11\n")
        added = runner.invoke(
            app, ["user", "add", "hana", "--password-stdin"], input="first-pass-1\n"
        )
        assert added.exit_code == 0, added.output
        changed = runner.invoke(
            app, ["user", "passwd", "hana", "--password-stdin"], input="second-pass-2\n"
        )
        assert changed.exit_code == 0, changed.output
        unknown = runner.invoke(
            app, ["user", "passwd", "nobody", "--password-stdin"], input="second-pass-2\n"
        )
        assert unknown.exit_code == 2
        off = runner.invoke(app, ["user", "deactivate", "hana"])
        assert off.exit_code == 0, off.output
        listed = runner.invoke(app, ["user", "list", "--json"])
        assert '"active": false' in listed.stdout
        from sqlmodel import Session as DbSession

        from study_app.db import make_engine

        engine = make_engine(app_settings.database_url)
        with DbSession(engine) as db:
            runner.invoke(app, ["user", "deactivate", "hana", "--reactivate"])
            assert accounts.authenticate(db=db, username="hana", password="second-pass-2")
            assert accounts.authenticate(db=db, username="hana", password="first-pass-1") is None
        engine.dispose()
        monkeypatch.setenv("STUDY_APP_DATABASE_URL", f"sqlite:///{tmp_path}/empty.db")
        get_settings.cache_clear()
        no_tables = runner.invoke(app, ["user", "list"])
        assert no_tables.exit_code == 1
        assert "study-app db init" in no_tables.output
    finally:
        get_settings.cache_clear()


def test_pages_redirect_to_login_and_the_api_answers_401(client, users) -> None:  # type: ignore[no-untyped-def]
    page = client.get("/", follow_redirects=False)
    assert page.status_code == 303
    assert page.headers["location"].startswith("/login?next=")
    assert client.get("/api/auth/me").status_code == 401
    assert client.get("/api/overview").status_code == 401


def test_login_form_sets_a_signed_httponly_lax_cookie(client, users) -> None:  # type: ignore[no-untyped-def]
    form = client.get("/login")
    assert form.status_code == 200
    token = re.search(r'name="csrf_token" value="([^"]+)"', form.text)
    assert token
    wrong = client.post(
        "/login",
        data={"username": "alice", "password": "nope-nope", "csrf_token": token.group(1)},
    )
    assert wrong.status_code == 401
    assert "Wrong user name or password" in wrong.text
    ok = client.post(
        "/login",
        data={"username": "alice", "password": PASSWORD, "csrf_token": token.group(1)},
        follow_redirects=False,
    )
    assert ok.status_code == 303
    cookie = ok.headers["set-cookie"].lower()
    assert "httponly" in cookie
    assert "samesite=lax" in cookie
    assert client.get("/api/auth/me").json()["username"] == "alice"


def test_login_form_without_csrf_token_is_refused(client, users) -> None:  # type: ignore[no-untyped-def]
    client.get("/login")
    response = client.post("/login", data={"username": "alice", "password": PASSWORD})
    assert response.status_code == 403


def test_changing_requests_need_the_csrf_header(client, users) -> None:  # type: ignore[no-untyped-def]
    headers = login(client, "alice")
    body = {"code": "P01", "age": 30, "gender": "female"}
    assert client.post("/api/participants", json=body).status_code == 403
    assert (
        client.post("/api/participants", json=body, headers={"X-CSRF-Token": "x"}).status_code
        == 403
    )
    assert client.post("/api/participants", json=body, headers=headers).status_code == 201


def test_analysts_read_but_change_nothing(client, users, app_db: Session) -> None:  # type: ignore[no-untyped-def]
    headers = login(client, "bob")
    assert client.get("/api/overview").status_code == 200
    assert client.get("/").status_code == 200
    refused = client.post("/api/participants", json={"code": "P01"}, headers=headers)
    assert refused.status_code == 403
    assert "analyst" in refused.json()["detail"]
    assert client.post("/api/observations", json={}, headers=headers).status_code == 403
    assert client.post("/api/sessions/1/start", headers=headers).status_code == 403
    assert (
        client.post(
            "/api/participants/1/exclude", json={"reason": "x"}, headers=headers
        ).status_code
        == 403
    )
    # the dashboard shows them no buttons that would change data
    page = client.get("/participants")
    assert 'action="/participants/enrol"' not in page.text


def test_logout_ends_the_session(client, users) -> None:  # type: ignore[no-untyped-def]
    headers = login(client, "alice")
    assert client.post("/api/auth/logout", headers=headers).status_code == 204
    assert client.get("/api/auth/me").status_code == 401


def test_a_new_login_rotates_the_csrf_token(client, users) -> None:  # type: ignore[no-untyped-def]
    first = login(client, "alice")
    second = login(client, "alice")
    assert first != second
    assert client.post("/api/participants", json={"code": "P9"}, headers=first).status_code == 403


def test_user_rows_hold_no_plain_password(client, users, app_db: Session) -> None:  # type: ignore[no-untyped-def]
    for user in app_db.exec(select(Experimenter)):
        assert PASSWORD not in user.password_hash


def test_repeated_wrong_passwords_are_throttled(client, users) -> None:  # type: ignore[no-untyped-def]
    for _ in range(5):
        wrong = client.post("/api/auth/login", json={"username": "alice", "password": "guess-1234"})
        assert wrong.status_code == 401
    blocked = client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert blocked.status_code == 429
    assert "too many failed logins" in blocked.json()["detail"]
    # another account is not affected
    assert client.post("/api/auth/login", json={"username": "bob", "password": PASSWORD}).is_success


def test_the_first_account_is_an_admin_and_promote_demote_move_along_the_roles(  # type: ignore[no-untyped-def]
    app_settings, monkeypatch
) -> None:
    """The README's first command makes an account that can manage the others; `user list`
    shows each one's role; promote/demote move an account, audited, never the last admin."""
    import json

    from sqlmodel import Session as DbSession
    from sqlmodel import select

    from study_app.cli.main import app
    from study_app.db import make_engine
    from study_app.models import AuditEvent
    from study_app.settings import get_settings

    monkeypatch.setenv("STUDY_APP_DATABASE_URL", app_settings.database_url)
    get_settings.cache_clear()
    runner = CliRunner()

    def users() -> dict[str, dict[str, object]]:
        listed = runner.invoke(app, ["user", "list", "--json"])
        assert listed.exit_code == 0, listed.output
        return {u["username"]: u for u in json.loads(listed.stdout)["users"]}

    try:
        first = runner.invoke(
            app, ["user", "add", "alice", "--password-stdin"], input="pw-alice-1\n"
        )
        assert first.exit_code == 0, first.output
        assert "experimenter and admin" in first.output
        second = runner.invoke(app, ["user", "add", "bob", "--password-stdin"], input="pw-bob-12\n")
        assert second.exit_code == 0 and "admin" not in second.output
        assert users()["alice"]["level"] == "admin" and users()["bob"]["level"] == "experimenter"
        text = runner.invoke(app, ["user", "list"]).stdout
        assert "alice  experimenter and admin" in text and "bob    experimenter" in text

        down = runner.invoke(app, ["user", "demote", "bob"])
        assert down.exit_code == 0, down.output
        assert "experimenter -> analyst" in down.output
        assert users()["bob"]["role"] == "analyst"
        assert runner.invoke(app, ["user", "demote", "bob"]).exit_code == 2  # nothing below
        up = runner.invoke(app, ["user", "promote", "bob", "--to", "admin"])
        assert up.exit_code == 0, up.output
        assert users()["bob"] == users()["bob"] | {"role": "experimenter", "admin": True}
        wrong_way = runner.invoke(app, ["user", "promote", "bob", "--to", "analyst"])
        assert wrong_way.exit_code == 2 and "use `demote`" in wrong_way.output

        assert runner.invoke(app, ["user", "demote", "alice", "--to", "analyst"]).exit_code == 0
        last = runner.invoke(app, ["user", "demote", "bob"])
        assert last.exit_code == 2 and "only admin" in last.output
        assert users()["bob"]["admin"] is True
        alone = runner.invoke(app, ["user", "deactivate", "bob"])
        assert alone.exit_code == 2 and "only active admin" in alone.output
        assert runner.invoke(app, ["user", "promote", "nobody"]).exit_code == 2

        engine = make_engine(app_settings.database_url)
        with DbSession(engine) as db:
            actions = [
                e.action for e in db.exec(select(AuditEvent).where(AuditEvent.actor == "cli"))
            ]
        engine.dispose()
        assert actions.count("user.role") == 3 and "user.not_admin" in actions
    finally:
        get_settings.cache_clear()


def test_a_first_analyst_account_is_told_how_to_make_an_admin(app_settings, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from study_app.cli.main import app
    from study_app.settings import get_settings

    monkeypatch.setenv("STUDY_APP_DATABASE_URL", app_settings.database_url)
    get_settings.cache_clear()
    try:
        added = CliRunner().invoke(
            app,
            ["user", "add", "ann", "--role", "analyst", "--password-stdin"],
            input="pw-ann-123\n",
        )
        assert added.exit_code == 0, added.output
        assert "user promote NAME --to admin" in added.output
    finally:
        get_settings.cache_clear()
