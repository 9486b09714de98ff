"""The edge of the app: Host allowlist, body size, security headers, no inline scripts."""

from __future__ import annotations

import re
from typing import Any

import pytest
from starlette.websockets import WebSocketDisconnect

from study_app.api.edge import (
    NO_BODY,
    BodyRefusedError,
    allowed_hosts,
    check_body,
    host_name,
    json_depth_exceeds,
)
from tests.dashboard.conftest import enrol, run_tasks


def test_a_body_over_the_limit_is_refused_before_it_is_read(sqlite_secured: Any) -> None:
    client, headers, _ = sqlite_secured
    big = b'{"username": "' + b"x" * 1_100_000 + b'", "password": "y"}'
    declared = client.post(
        "/api/auth/login", content=big, headers={"Content-Type": "application/json"}
    )
    assert declared.status_code == 413
    assert "larger than 1000000 bytes" in declared.json()["detail"]

    def chunks() -> Any:  # no Content-Length: counted as it arrives
        for _ in range(12):
            yield b"x" * 100_000

    streamed = client.post(
        "/api/participants", content=chunks(), headers={**headers, "Content-Type": "text/plain"}
    )
    assert streamed.status_code == 413
    small = client.post("/api/participants", json={"code": "P01"}, headers=headers)
    assert small.status_code == 201


def test_the_limit_is_a_setting(sqlite_url: str) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from tests.security.conftest import prepared_settings

    settings = prepared_settings(sqlite_url, max_body_bytes=100)
    with TestClient(create_app(settings)) as client:
        response = client.post("/api/auth/login", json={"username": "a" * 80, "password": "b"})
        assert response.status_code == 413


def test_json_depth_scan_ignores_brackets_inside_strings() -> None:
    assert json_depth_exceeds(b"[" * 40 + b"]" * 40, 32)
    assert not json_depth_exceeds(b'{"a": "' + b"[" * 100 + b'"}', 32)
    assert not json_depth_exceeds(b'{"a": "\\"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["}', 32)
    assert not json_depth_exceeds(b"[" * 32 + b"]" * 32, 32)


def test_host_allowlist_from_the_public_url() -> None:
    hosts = allowed_hosts(public_base_url="https://Lab.Example.org:8443/study", extra=["tab.local"])
    assert {"lab.example.org", "tab.local", "localhost", "127.0.0.1", "[::1]"} <= hosts
    assert "evil.example" not in hosts
    assert host_name("lab.example.org:8443") == "lab.example.org"
    assert host_name("[::1]:8000") == "[::1]"


@pytest.mark.slow
def test_foreign_host_headers_are_refused_and_links_use_the_allowed_host(
    sqlite_url: str,
) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from tests.dashboard.conftest import fast_robot, login
    from tests.security.conftest import prepared_settings

    settings = prepared_settings(sqlite_url, public_base_url="https://study.example.org")
    app = create_app(settings, robot_client=fast_robot())
    # https: the cookie is Secure once the public URL is https
    with TestClient(app, base_url="https://testserver") as client:
        headers = login(client, "alice")
        evil = client.get("/api/overview", headers={"Host": "evil.example"})
        assert evil.status_code == 400
        assert "evil.example" in evil.json()["detail"]
        assert "x-frame-options" in evil.headers
        participant = enrol(client, headers, "P01")
        session_id = participant["sessions"][0]["id"]
        run_tasks(client, headers, session_id)
        link = client.post(f"/api/sessions/{session_id}/questionnaire", headers=headers).json()
        assert link["url"].startswith("https://study.example.org/q/")
        other = client.get(
            f"/api/sessions/{session_id}/questionnaire", headers={"Host": "localhost"}
        )
        assert other.json()["url"].startswith("https://study.example.org/q/")
        evil_host = {"Host": "evil.example"}
        with (
            pytest.raises(WebSocketDisconnect) as closed,
            client.websocket_connect("/api/live/ws", headers=evil_host) as ws,
        ):
            ws.receive_text()
        assert closed.value.code == 1008


def _inline_scripts_and_styles(html: str) -> list[str]:
    found = []
    for match in re.finditer(r"<script\b([^>]*)>(.*?)</script>", html, re.DOTALL | re.I):
        attributes, body = match.group(1), match.group(2)
        if "src=" not in attributes and "application/json" not in attributes and body.strip():
            found.append(match.group(0)[:80])
    found += re.findall(r"<style\b", html, re.I)
    found += re.findall(r"\sstyle=\"", html)
    found += re.findall(r"\son[a-z]+=\"", html)
    return found


@pytest.mark.slow
def test_participant_pages_carry_a_strict_csp_and_no_inline_code(sqlite_secured: Any) -> None:
    client, headers, _ = sqlite_secured
    participant = enrol(client, headers, "P01")
    session_id = participant["sessions"][0]["id"]
    run_tasks(client, headers, session_id)
    link = client.post(f"/api/sessions/{session_id}/questionnaire", headers=headers).json()
    token = link["token"]
    page = client.get(f"/q/{token}")
    assert page.status_code == 200
    csp = page.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "unsafe-inline" not in csp
    assert "frame-ancestors 'none'" in csp
    assert page.headers["x-frame-options"] == "DENY"
    assert page.headers["x-content-type-options"] == "nosniff"
    assert page.headers["referrer-policy"] == "no-referrer"
    assert _inline_scripts_and_styles(page.text) == []
    for path in ("/static/participant/questionnaire.js", "/static/participant/thanks.js"):
        asset = client.get(path)
        assert asset.status_code == 200
        assert asset.headers["x-content-type-options"] == "nosniff"


@pytest.mark.slow
def test_dashboard_pages_allow_no_inline_scripts(sqlite_secured: Any) -> None:
    client, headers, _ = sqlite_secured
    participant = enrol(client, headers, "P01")
    for path in ("/", "/participants", f"/participants/{participant['id']}", "/live", "/login"):
        page = client.get(path)
        assert page.status_code == 200, path
        csp = page.headers["content-security-policy"]
        script_src = re.search(r"script-src ([^;]*)", csp)
        assert script_src and script_src.group(1).strip() == "'self'", csp
        scripts = [s for s in _inline_scripts_and_styles(page.text) if s.startswith("<script")]
        assert scripts == [], (path, scripts)
        assert page.headers["x-frame-options"] == "DENY"


def test_nul_in_the_url_is_a_400(sqlite_secured: Any) -> None:
    client, _, _ = sqlite_secured
    for path in ("/q/abc%00def", "/api/q/abc%00/answers", "/api/participants?x=%00"):
        response = client.get(path)
        assert response.status_code == 400, path
        assert "NUL" in response.json()["detail"]


def test_two_host_or_content_headers_are_refused(sqlite_secured: Any) -> None:
    """With two Host headers the app once built links from the first (``evil.example``) while
    the allowlist checked the last; now neither is read."""
    client, headers, _ = sqlite_secured
    for name, values in (
        ("Host", ("evil.example", "localhost")),
        ("Content-Length", ("2", "2")),
        ("Content-Type", ("application/json", "application/json")),
    ):
        response = client.post(
            "/api/participants",
            content=b"{}",
            headers=[*headers.items(), *((name, value) for value in values)],
        )
        assert response.status_code == 400, (name, response.text)
        assert f"two {name} headers" in response.json()["detail"]


def test_testserver_is_refused_unless_allowed(sqlite_url: str) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from tests.security.conftest import prepared_settings

    settings = prepared_settings(sqlite_url, allowed_hosts=[])
    with TestClient(create_app(settings)) as client:
        refused = client.get("/healthz")
        assert refused.status_code == 400 and "'testserver'" in refused.json()["detail"]
        assert client.get("/healthz", headers={"Host": "127.0.0.1:8000"}).status_code == 200
    assert "testserver" not in allowed_hosts(public_base_url=None)


@pytest.mark.parametrize(
    ("content_type", "body", "status", "words"),
    [
        ("application/x-www-form-urlencoded", b"note=a%00b", 422, "NUL"),
        ("application/x-www-form-urlencoded", b"n%00ote=ab", 422, "NUL"),
        ("application/x-www-form-urlencoded", b"note=%ED%A0%80", 400, "not UTF-8"),
        ("application/x-www-form-urlencoded; charset=utf-8", b"note=%FF", 400, "not UTF-8"),
        ("multipart/form-data; boundary=x", b"--x\r\n\x00", 422, "NUL"),
        ("text/plain", b"[" * 100_000, 422, "nested deeper"),
        ("", b'{"n": ' + b"9" * 5000 + b"}", 422, "5000 characters"),
        ("application/xml", b"<a/>", 400, "not JSON"),
    ],
)
def test_one_parser_for_every_content_type(
    content_type: str, body: bytes, status: int, words: str
) -> None:
    with pytest.raises(BodyRefusedError) as refused:
        check_body(content_type, body)
    assert refused.value.status == status and words in str(refused.value)


def test_good_bodies_pass_the_parser() -> None:
    assert check_body("application/x-www-form-urlencoded", b"note=caf%C3%A9&x=") is NO_BODY
    assert check_body("text/plain", b'{"a": [1, 2.5, "\\u00e9"]}') == {"a": [1, 2.5, "é"]}
    assert check_body("", b"  ") is NO_BODY
