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
    orders = json.loads(result.stdout)["orders"]
    assert len(orders) == 6
    assert orders[4] == orders[0]
    assert all(sorted(o) == ["R+S+", "R+S-", "R-S+", "R-S-"] for o in orders)


def test_schedule_refuses_a_bad_protocol(tmp_path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.toml"
    bad.write_text("[study]\nname = 'x'\n", encoding="utf-8")
    result = CliRunner().invoke(app, ["schedule", "-n", "2", "--protocol", str(bad)])
    assert result.exit_code == 2
    assert "required key is missing" in result.stderr
