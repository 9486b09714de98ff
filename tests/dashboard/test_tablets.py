"""Tablets on the lab network: the dashboard warns when the questionnaire links point at this
computer's loopback address (or the server listens there only), and `serve` says so at start."""

from __future__ import annotations

from typing import Any

import pytest

from study_app.cli.serve import startup_summary
from study_app.services.tablets import is_loopback, link_warning
from study_app.settings import Settings
from tests.dashboard.conftest import enrol, fast_robot, login, wait


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.8.0.1", True),
        ("localhost", True),
        ("::1", True),
        ("[::1]", True),
        ("192.168.1.20", False),
        ("lab-pc.local", False),
        ("0.0.0.0", False),
    ],
)
def test_loopback_addresses(host: str, loopback: bool) -> None:
    assert is_loopback(host) is loopback


def test_link_warnings() -> None:
    assert "this computer itself" in (
        link_warning(base_url="http://127.0.0.1:8000", bound_host="0.0.0.0", port=8000) or ""
    )
    only_here = link_warning(base_url="http://192.168.1.20:8000", bound_host="127.0.0.1", port=8000)
    assert only_here and "listens on 127.0.0.1 only" in only_here and "--host 0.0.0.0" in only_here
    assert (
        link_warning(base_url="http://192.168.1.20:8000", bound_host="0.0.0.0", port=8000) is None
    )


def _running_session_page(settings: Settings, base_url: str) -> str:
    from fastapi.testclient import TestClient

    from study_app.app import create_app

    with TestClient(create_app(settings, robot_client=fast_robot()), base_url=base_url) as client:
        headers = login(client, "alice")
        session_id = enrol(client, headers, "P01")["sessions"][0]["id"]
        client.post(f"/api/sessions/{session_id}/start", headers=headers)
        wait(client, session_id, "start_task")
        return str(client.get(f"/sessions/{session_id}").text)


def test_the_session_page_warns_when_links_point_at_loopback(
    app_settings: Settings, users: None
) -> None:
    page = _running_session_page(app_settings, "http://127.0.0.1:8000")
    assert 'id="tablet-warning"' in page
    assert "STUDY_APP_PUBLIC_BASE_URL=" in page


def test_no_warning_with_a_public_base_url_and_a_server_on_the_network(
    app_settings: Settings, users: None
) -> None:
    settings = app_settings.model_copy(
        update={"public_base_url": "http://192.168.1.20:8000", "host": "0.0.0.0"}
    )
    page = _running_session_page(settings, "http://127.0.0.1:8000")
    assert 'id="tablet-warning"' not in page


def _summary(**changes: Any) -> str:
    arguments: dict[str, Any] = {
        "database_url": "postgresql+psycopg://lab:secret@db.lab:5432/study",
        "study_name": "senft2020",
        "study_title": "Would You Mind Me if I Pass by You?",
        "protocol_source": "senft2020.toml",
        "protocol_sha256": "ab" * 32,
        "robot_url": None,
        "host": "0.0.0.0",
        "port": 8000,
        "public_base_url": "http://192.168.1.20:8000",
        "accounts": (2, 1),
    }
    arguments.update(changes)
    return "\n".join(startup_summary(**arguments))


def test_the_startup_summary_names_database_protocol_robot_url_and_accounts() -> None:
    text = _summary()
    assert "postgresql+psycopg://lab:***@db.lab:5432/study" in text and "secret" not in text
    assert "senft2020.toml" in text and "simulated robot" in text
    assert "every network interface" in text
    assert "links start with http://192.168.1.20:8000" in text
    assert "2 active, 1 of them admin" in text and "warning" not in text
    assert "blind" not in text
    assert "promote NAME --to admin" in _summary(accounts=(2, 0))
    assert "blind      forced" in _summary(blind_forced=True)
    first_day = _summary(
        host="127.0.0.1", public_base_url=None, accounts=(0, 0), robot_url="ws://robot.lab:8765"
    )
    assert "remote controller at ws://robot.lab:8765" in first_day
    assert "this computer only" in first_day and "warning" in first_day
    assert "none yet: make yours with `study-app user add NAME` (the first" in first_day
