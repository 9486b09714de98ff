"""The app answers /healthz and the schedule command prints the orders."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from study_app.cli.main import app


def test_healthz_checks_the_database(client) -> None:  # type: ignore[no-untyped-def]
    response = client.get("/healthz")
    assert response.status_code == 200
    assert response.json()["database"] == "ok"


def test_healthz_reports_an_unreachable_database(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from study_app.settings import Settings

    # A folder where the database file should be: SQLite cannot open it.
    not_a_file = tmp_path / "study.db"
    not_a_file.mkdir()
    settings = Settings(
        database_url=f"sqlite:///{not_a_file}", secret_key="healthz-test-key-0123456789"
    )
    with TestClient(create_app(settings)) as test_client:
        response = test_client.get("/healthz")
    assert response.status_code == 503
    assert response.json()["status"] == "error"


def test_schedule_json_prints_williams_orders() -> None:
    result = CliRunner().invoke(app, ["schedule", "--participants", "6", "--json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert [row["participant"] for row in rows] == [1, 2, 3, 4, 5, 6]
    assert all(row["group"] == {} for row in rows)
    orders = [row["order"] for row in rows]
    assert orders[4] == orders[0]
    paper = ["rotation=off,slide=off", "rotation=off,slide=on", "rotation=on,slide=off"]
    assert all(sorted(o) == [*paper, "rotation=on,slide=on"] for o in orders)


def test_schedule_json_gives_between_groups() -> None:
    from study_app.resources import protocols_dir

    between = protocols_dir() / "examples" / "step_distance_between.toml"
    result = CliRunner().invoke(
        app, ["schedule", "--protocol", str(between), "--participants", "4", "--json"]
    )
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout) == [
        {
            "participant": 1,
            "group": {"step_distance": "far"},
            "order": ["rotation=on", "rotation=off"],
        },
        {
            "participant": 2,
            "group": {"step_distance": "near"},
            "order": ["rotation=on", "rotation=off"],
        },
        {
            "participant": 3,
            "group": {"step_distance": "far"},
            "order": ["rotation=off", "rotation=on"],
        },
        {
            "participant": 4,
            "group": {"step_distance": "near"},
            "order": ["rotation=off", "rotation=on"],
        },
    ]


def test_schedule_refuses_a_bad_protocol(tmp_path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.toml"
    bad.write_text("[study]\nname = 'x'\n", encoding="utf-8")
    result = CliRunner().invoke(app, ["schedule", "-n", "2", "--protocol", str(bad)])
    assert result.exit_code == 2
    assert "required key is missing" in result.stderr


def test_schedule_is_the_studys_own_and_refused_in_blind_mode_without_an_admin(  # type: ignore[no-untyped-def]
    app_settings, monkeypatch
) -> None:
    """The schedule lists the orders the study hands out (its permuted blocks, not the square
    in turn); a blind study's schedule needs an admin's password, and the reveal is audited."""
    from sqlmodel import Session, select

    from study_app.db import make_engine
    from study_app.models import AuditEvent
    from study_app.services import accounts, participants
    from study_app.services.studies import current_study
    from study_app.settings import get_settings

    engine = make_engine(app_settings.database_url)
    with Session(engine) as db:
        study = current_study(db=db)
        assert study is not None
        enrolled = [
            participants.enrol(db=db, study=study, code=f"P{k:02d}").condition_order
            for k in range(1, 9)
        ]
        boss = accounts.create_user(
            db=db, username="boss", password="boss-pass-123", role="experimenter"
        )
        boss.is_admin = True
        accounts.create_user(db=db, username="carl", password="carl-pass-123", role="experimenter")
        db.commit()
    monkeypatch.setenv("STUDY_APP_DATABASE_URL", app_settings.database_url)
    get_settings.cache_clear()
    runner = CliRunner()
    try:
        shown = runner.invoke(app, ["schedule", "-n", "8", "--json"])
        assert shown.exit_code == 0, shown.output
        assert [row["order"] for row in json.loads(shown.stdout)] == enrolled

        monkeypatch.setenv("STUDY_APP_BLIND_MODE", "true")
        get_settings.cache_clear()
        refused = runner.invoke(app, ["schedule", "-n", "8"])
        assert refused.exit_code == 2 and "the study is blind" in refused.output
        assert "rotation=on,slide=on" not in refused.output
        not_admin = runner.invoke(
            app,
            ["schedule", "-n", "8", "--as-admin", "carl", "--password-stdin"],
            input="carl-pass-123\n",
        )
        assert not_admin.exit_code == 2 and "not an active admin" in not_admin.output
        wrong = runner.invoke(
            app, ["schedule", "-n", "8", "--as-admin", "boss", "--password-stdin"], input="x\n"
        )
        assert wrong.exit_code == 2
        revealed = runner.invoke(
            app,
            ["schedule", "-n", "8", "--json", "--as-admin", "boss", "--password-stdin"],
            input="boss-pass-123\n",
        )
        assert revealed.exit_code == 0, revealed.output
        assert [row["order"] for row in json.loads(revealed.stdout)] == enrolled
        with Session(engine) as db:
            reveals = db.exec(select(AuditEvent).where(AuditEvent.action == "schedule.reveal"))
            assert [e.actor for e in reveals] == ["boss"]
    finally:
        get_settings.cache_clear()
        engine.dispose()


def test_a_start_that_fails_closes_the_database_connections(app_settings, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A server whose start fails after it used the database leaves no pooled connection open
    (on PostgreSQL the garbage collector would otherwise find it, long after the failure)."""
    import pytest
    from fastapi.testclient import TestClient

    import study_app.app as app_module

    def unreadable_audit_log(engine):  # type: ignore[no-untyped-def]
        with engine.connect():
            pass
        raise RuntimeError("the audit log cannot be read")

    monkeypatch.setattr(app_module, "check_audit_log", unreadable_audit_log)
    served = app_module.create_app(app_settings)
    with pytest.raises(RuntimeError, match="audit log"), TestClient(served):
        pass
    assert served.state.engine.pool.checkedin() == 0
