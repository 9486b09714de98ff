"""A bounded schemathesis run over the OpenAPI spec against a real uvicorn, on both databases.

Logged in as an experimenter (cookie and CSRF token), with a real questionnaire link for the
participant routes. Checks: no 5xx, every status code, content type and response body as the
spec declares it. Every body goes out in turn with its declared Content-Type and with wrong or
empty ones (``schemathesis_hooks.py``). Fixed seed and example budget: about a minute per
database on 2 cores.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from tests.dashboard.conftest import PASSWORD, run_tasks
from tests.security.conftest import SECRET, prepared_settings

PROJECT_DIR = Path(__file__).resolve().parents[2]
MAX_EXAMPLES = 15
SEED = 20261215
EXCLUDED_PATHS = (
    "/api/auth/logout",  # would end the run's own login
    "/api/sessions/{session_id}/wait",  # a long poll: each example would wait up to 300 s
)
CHECKS = (
    "not_a_server_error,status_code_conformance,content_type_conformance,"
    "response_schema_conformance"
)


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.fixture
def server(database_url: str, tmp_path: Path) -> Iterator[str]:
    """uvicorn serving the app on a free 127.0.0.1 port; its base URL."""
    prepared_settings(database_url)
    port = _free_port()
    env = {
        **os.environ,
        "PYTHONPATH": str(PROJECT_DIR),
        "STUDY_APP_DATABASE_URL": database_url,
        "STUDY_APP_SECRET_KEY": SECRET,
        "STUDY_APP_ROBOT_SPEED": "fast",  # a session's tasks in about a second
    }
    log = (tmp_path / "server.log").open("w")
    process = subprocess.Popen(
        [sys.executable, "-m", "uvicorn", "study_app.app:create_app", "--factory",
         "--host", "127.0.0.1", "--port", str(port)],
        env=env, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                if httpx.get(base + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        else:
            pytest.fail("the server did not start: " + (tmp_path / "server.log").read_text())
        yield base
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
        log.close()
        server_log = (tmp_path / "server.log").read_text()
        assert "Traceback" not in server_log, server_log[-4000:]


@pytest.mark.slow
def test_the_api_keeps_to_its_spec_under_generated_input(server: str, tmp_path: Path) -> None:
    with httpx.Client(base_url=server) as client:
        _run_schemathesis(client, server, tmp_path)


def _run_schemathesis(client: httpx.Client, server: str, tmp_path: Path) -> None:
    me = client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert me.status_code == 200, me.text
    headers = {"X-CSRF-Token": me.json()["csrf_token"]}
    for code in ("P01", "P02", "P03"):
        assert client.post("/api/participants", json={"code": code}, headers=headers).is_success
    state = run_tasks(client, headers, 1)  # the link is made after the session's tasks
    link = client.post("/api/sessions/1/questionnaire", headers=headers)
    assert link.status_code == 200, (link.text, state["status"])
    (tmp_path / "schemathesis.toml").write_text(
        f'[parameters]\n"path.token" = "{link.json()["token"]}"\n'
    )
    cookie = client.cookies["study_app_session"]
    command = [
        str(Path(sys.executable).with_name("schemathesis")),
        "--config-file", str(tmp_path / "schemathesis.toml"),
        "run", server + "/openapi.json",
        "--header", f"Cookie: study_app_session={cookie}",
        "--header", f"X-CSRF-Token: {headers['X-CSRF-Token']}",
        "--checks", CHECKS,
        "--max-examples", str(MAX_EXAMPLES),
        "--seed", str(SEED),
        "--workers", "1",
        "--no-shrink",
        "--request-timeout", "30",
        "--generation-database", "none",
        "--no-color",
    ]  # fmt: skip
    for path in EXCLUDED_PATHS:
        command += ["--exclude-path", path]
    started = time.monotonic()
    hooks_env = {
        **os.environ,
        "PYTHONPATH": str(PROJECT_DIR),
        "SCHEMATHESIS_HOOKS": "tests.security.schemathesis_hooks",
        "STUDY_APP_SCHEMATHESIS_HOOK_LOG": str(tmp_path / "content-types.log"),
    }
    result = subprocess.run(
        command,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=400,
        check=False,
        env=hooks_env,
    )
    elapsed_s = time.monotonic() - started
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-6000:]
    assert "generated" in output
    changed = (tmp_path / "content-types.log").read_text().splitlines()
    for wrong in ("'text/plain'", "''", "'application/octet-stream'"):
        assert sum(line.endswith(wrong) for line in changed) > 20, wrong
    # the login stayed valid all along (a logged-out run would only have tested the 401s)
    assert client.get("/api/auth/me").status_code == 200
    print(f"schemathesis: {elapsed_s:.0f} s; " + output.strip().splitlines()[-1])
