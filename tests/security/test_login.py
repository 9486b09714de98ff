"""Login throttle and sessions: normalised names, atomic counts, revocation, the secret key."""

from __future__ import annotations

import os
import stat
import threading
from pathlib import Path
from typing import Any

import pytest
from sqlmodel import Session

from study_app.db import make_engine
from study_app.services import accounts, login_throttle
from tests.dashboard.conftest import PASSWORD, login


def _try(client: Any, username: str, password: str = "wrong-password") -> int:
    response = client.post("/api/auth/login", json={"username": username, "password": password})
    return int(response.status_code)


@pytest.mark.parametrize(
    "variant", [" alice", "alice\u3000", "alice\u2003", "ＡＬＩＣＥ", "Alice "]
)
def test_name_variants_count_against_the_same_account(sqlite_secured: Any, variant: str) -> None:
    client, _, _ = sqlite_secured
    for _ in range(login_throttle.FREE_ATTEMPTS_PER_ACCOUNT):
        assert _try(client, "alice") == 401
    # the variant is the same account for the throttle ...
    assert _try(client, variant) == 429
    assert _try(client, variant, PASSWORD) == 429
    # ... and for login itself
    assert accounts.normalise_username(variant) == "alice"


def test_variants_of_the_name_log_in(sqlite_secured: Any) -> None:
    client, _, _ = sqlite_secured
    assert _try(client, "ＡＬＩＣＥ\u3000", PASSWORD) == 200
    assert client.get("/api/auth/me").json()["username"] == "alice"


def test_parallel_wrong_tries_all_count_and_few_reach_the_password_check(
    database_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """30 parallel attempts: every one counted, at most the free ones check the password."""
    from tests.security.conftest import prepared_settings

    prepared_settings(database_url)
    engine = make_engine(database_url)
    keys = login_throttle.keys_for(client_ip="10.0.0.9", account="alice")
    results: list[float | None] = []
    lock = threading.Lock()
    barrier = threading.Barrier(30)

    def attempt() -> None:
        barrier.wait()
        wait = login_throttle.reserve_attempt(engine=engine, keys=keys, now_s=1_000_000.0)
        with lock:
            results.append(wait)

    threads = [threading.Thread(target=attempt) for _ in range(30)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    allowed = [r for r in results if r is None]
    assert len(results) == 30
    assert len(allowed) == login_throttle.FREE_ATTEMPTS_PER_ACCOUNT
    from sqlalchemy import select

    from study_app.models import LoginThrottle

    with Session(engine) as db:
        row = db.exec(select(LoginThrottle).where(LoginThrottle.key == keys[0].key)).scalar_one()
        assert row.attempts == login_throttle.FREE_ATTEMPTS_PER_ACCOUNT
        assert row.next_allowed_at_s == pytest.approx(1_000_000.0 + login_throttle.FIRST_DELAY_S)
    engine.dispose()


def test_backoff_doubles_and_then_lets_one_try_through(sqlite_url: str) -> None:
    from tests.security.conftest import prepared_settings

    prepared_settings(sqlite_url)
    engine = make_engine(sqlite_url)
    keys = login_throttle.keys_for(client_ip="10.0.0.1", account="alice")[:1]
    now = 5_000.0
    for _ in range(5):
        assert login_throttle.reserve_attempt(engine=engine, keys=keys, now_s=now) is None
    waits = []
    for _ in range(6):
        wait = login_throttle.reserve_attempt(engine=engine, keys=keys, now_s=now)
        assert wait is not None
        waits.append(wait)
        now += wait
        assert login_throttle.reserve_attempt(engine=engine, keys=keys, now_s=now) is None
    assert waits == [30.0, 60.0, 120.0, 240.0, 480.0, 900.0]
    # capped, and forgotten after a quiet quarter of an hour
    now += login_throttle.FORGET_AFTER_S + login_throttle.MAX_DELAY_S + 1
    for _ in range(4):
        assert login_throttle.reserve_attempt(engine=engine, keys=keys, now_s=now) is None
    engine.dispose()


@pytest.mark.slow
def test_an_attacker_on_one_address_does_not_lock_the_owner_out(sqlite_url: str) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from tests.security.conftest import prepared_settings

    app = create_app(prepared_settings(sqlite_url))
    with TestClient(app, client=("203.0.113.7", 50000)) as attacker:
        for _ in range(8):
            assert _try(attacker, "alice") in (401, 429)
        assert _try(attacker, "alice", PASSWORD) == 429
    with TestClient(app, client=("192.168.1.20", 50001)) as owner:
        assert _try(owner, "alice", PASSWORD) == 200


@pytest.mark.slow
def test_one_address_guessing_many_accounts_is_slowed_too(sqlite_url: str) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from tests.security.conftest import prepared_settings

    app = create_app(prepared_settings(sqlite_url))
    with TestClient(app, client=("203.0.113.8", 50000)) as attacker:
        codes = [_try(attacker, f"user{n}") for n in range(login_throttle.FREE_ATTEMPTS_PER_IP + 2)]
    assert (
        codes[: login_throttle.FREE_ATTEMPTS_PER_IP] == [401] * login_throttle.FREE_ATTEMPTS_PER_IP
    )
    assert codes[-1] == 429


def test_a_429_says_how_long_to_wait(sqlite_secured: Any) -> None:
    client, _, _ = sqlite_secured
    for _ in range(5):
        _try(client, "bob")
    refused = client.post("/api/auth/login", json={"username": "bob", "password": PASSWORD})
    assert refused.status_code == 429
    assert int(refused.headers["retry-after"]) >= 1
    assert "wait" in refused.json()["detail"]


# ----------------------------------------------------------------------------- sessions


def _replay(app: Any, cookie: str) -> int:
    from fastapi.testclient import TestClient

    with TestClient(app, cookies={"study_app_session": cookie}) as other:
        return int(other.get("/api/auth/me").status_code)


def test_logout_revokes_the_cookie_everywhere(secured: Any) -> None:
    client, headers, _ = secured
    cookie = client.cookies["study_app_session"]
    assert _replay(client.app, cookie) == 200
    assert client.post("/api/auth/logout", headers=headers).status_code == 204
    assert _replay(client.app, cookie) == 401  # a copy of the old cookie is worth nothing


def test_password_change_and_deactivation_revoke_sessions(secured: Any) -> None:
    client, _, database_url = secured
    cookie = client.cookies["study_app_session"]
    engine = make_engine(database_url)
    with Session(engine) as db:
        accounts.set_password(db=db, username="alice", password="a-new-password-9")
        db.commit()
    assert _replay(client.app, cookie) == 401
    assert client.get("/api/auth/me").status_code == 401
    login_again = client.post(
        "/api/auth/login", json={"username": "alice", "password": "a-new-password-9"}
    )
    assert login_again.status_code == 200
    with Session(engine) as db:
        accounts.set_active(db=db, username="alice", active=False)
        db.commit()
    assert client.get("/api/auth/me").status_code == 401
    engine.dispose()


def test_a_login_deletes_sessions_expired_over_a_day_ago(secured: Any) -> None:
    from datetime import timedelta

    from sqlmodel import select

    from study_app.models import LoginSession, utcnow

    client, _, database_url = secured
    engine = make_engine(database_url)
    with Session(engine) as db:
        user = accounts.get_user(db=db, username="alice")
        assert user is not None and user.id is not None
        for age_h, token in ((30, "old"), (2, "recent")):
            db.add(
                LoginSession(
                    token_sha256=f"{token}-".ljust(64, "0"),
                    experimenter_id=user.id,
                    expires_at=utcnow() - timedelta(hours=age_h),
                )
            )
        db.commit()
    login_again = client.post("/api/auth/login", json={"username": "alice", "password": PASSWORD})
    assert login_again.is_success
    with Session(engine) as db:
        kept = {row.token_sha256.split("-")[0] for row in db.exec(select(LoginSession))}
    engine.dispose()
    # the day-old expired row is gone; the recently expired one and the live logins stay
    assert "old" not in kept and "recent" in kept
    assert len(kept - {"recent"}) >= 1


def test_a_cookie_forged_with_the_old_default_key_gets_nothing(sqlite_secured: Any) -> None:
    from itsdangerous import TimestampSigner

    client, _, _ = sqlite_secured
    import base64
    import json

    for secret in ("dev-only-change-me", "security-tests-secret-0123456789"):
        payload = base64.b64encode(json.dumps({"user_id": 1, "sid": "guess"}).encode())
        forged = TimestampSigner(secret).sign(payload).decode()
        assert _replay(client.app, forged) == 401


def test_the_websocket_closes_when_the_login_is_revoked(secured: Any) -> None:
    from starlette.websockets import WebSocketDisconnect

    from study_app.api import live

    client, headers, database_url = secured
    live.LOGIN_RECHECK_S = 0.2  # type: ignore[misc]
    try:
        with client.websocket_connect("/api/live/ws") as socket:
            assert socket.receive_json()["type"] == "status"
            engine = make_engine(database_url)
            with Session(engine) as db:
                accounts.set_active(db=db, username="alice", active=False)
                db.commit()
            engine.dispose()
            with pytest.raises(WebSocketDisconnect) as closed:
                for _ in range(100):
                    socket.receive_json()
            assert closed.value.code == 4401
    finally:
        live.LOGIN_RECHECK_S = 5.0  # type: ignore[misc]


def test_the_websocket_refuses_a_foreign_origin(sqlite_secured: Any) -> None:
    from starlette.websockets import WebSocketDisconnect

    client, _, _ = sqlite_secured
    with (
        pytest.raises(WebSocketDisconnect) as closed,
        client.websocket_connect(
            "/api/live/ws", headers={"Origin": "http://evil.example"}
        ) as socket,
    ):
        socket.receive_json()
    assert closed.value.code == 4403
    with client.websocket_connect("/api/live/ws", headers={"Origin": "http://testserver"}) as ok:
        assert ok.receive_json()["type"] == "status"


# ----------------------------------------------------------------------------- secret key


def test_known_and_short_keys_are_refused(sqlite_url: str) -> None:
    from study_app.app import create_app
    from study_app.secret_key import SecretKeyError, check_secret_key
    from study_app.settings import Settings

    for weak in ("dev-only-change-me", "changeme", "short-key", "a" * 16, "ab" * 40, "0123" * 8):
        with pytest.raises(SecretKeyError, match="STUDY_APP_SECRET_KEY"):
            create_app(Settings(database_url=sqlite_url, secret_key=weak))
    with pytest.raises(SecretKeyError, match="too regular"):
        check_secret_key("aaaaaaaaaaaaaaaa")
    # random keys of the shortest allowed length pass (1000 draws: no flaky refusal)
    import secrets

    for _ in range(1000):
        assert check_secret_key(secrets.token_urlsafe(12))


def test_an_unset_key_is_generated_once_with_mode_0600(sqlite_url: str, tmp_path: Path) -> None:
    from study_app.app import create_app
    from study_app.secret_key import default_key_file, resolve_secret_key
    from study_app.settings import Settings

    create_app(Settings(database_url=sqlite_url, secret_key=None))
    path = default_key_file(sqlite_url)
    assert path.name.endswith(".db.secret_key") and path.exists()
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    first = path.read_text().strip()
    assert len(first) >= 48
    again = resolve_secret_key(secret_key=None, secret_key_file=None, database_url=sqlite_url)
    assert again == first  # the next start (or another worker) signs with the same key
    configured = tmp_path / "keys" / "study.key"
    made = resolve_secret_key(secret_key=None, secret_key_file=configured, database_url=sqlite_url)
    assert configured.read_text().strip() == made != first
    os.chmod(configured, 0o644)
    from study_app.secret_key import SecretKeyError

    with pytest.raises(SecretKeyError, match="chmod 600"):
        resolve_secret_key(secret_key=None, secret_key_file=configured, database_url=sqlite_url)


def test_sessions_survive_a_restart_with_the_generated_key(sqlite_url: str) -> None:
    from fastapi.testclient import TestClient

    from study_app.app import create_app
    from study_app.settings import Settings
    from tests.security.conftest import prepared_settings

    prepared_settings(sqlite_url)
    settings = Settings(database_url=sqlite_url, secret_key=None)
    with TestClient(create_app(settings)) as first:
        login(first, "alice")
        cookie = first.cookies["study_app_session"]
    assert _replay(create_app(settings), cookie) == 200


@pytest.mark.slow
@pytest.mark.parametrize("trusted", [False, True], ids=["no-proxy", "proxy-trusted"])
def test_serve_believes_x_forwarded_for_only_from_a_trusted_proxy(
    sqlite_url: str, tmp_path: Path, trusted: bool
) -> None:
    """Before: uvicorn believed X-Forwarded-For from loopback, so a local process named a new
    address for every guess and the throttle never stopped it."""
    import json
    import socket
    import subprocess
    import sys
    import time

    import httpx

    from tests.security.conftest import SECRET, prepared_settings

    prepared_settings(sqlite_url)
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    env = {
        **os.environ,
        "STUDY_APP_DATABASE_URL": sqlite_url,
        "STUDY_APP_SECRET_KEY": SECRET,
        "STUDY_APP_TRUSTED_PROXIES": json.dumps(["127.0.0.1"] if trusted else []),
    }
    command = [str(Path(sys.executable).with_name("study-app")), "serve", "--port", str(port)]
    log = (tmp_path / "serve.log").open("w")
    server = subprocess.Popen(command, env=env, cwd=tmp_path, stdout=log, stderr=log)
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(base + "/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.2)
        statuses = [
            httpx.post(
                base + "/api/auth/login",
                json={"username": "alice", "password": "wrong-password"},
                headers={"X-Forwarded-For": f"203.0.113.{n}"},
                timeout=30,
            ).status_code
            for n in range(7)
        ]
    finally:
        server.terminate()
        server.wait(timeout=20)
        log.close()
    if trusted:
        assert statuses == [401] * 7  # seven addresses, each with its free tries
    else:
        assert statuses[:5] == [401] * 5 and statuses[5:] == [429, 429], statuses
