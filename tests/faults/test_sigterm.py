"""SIGTERM stops a real ``study-app serve`` within 5 s, even with long polls and live sockets open.

The long polls ask for a step that never comes (the session is never started) with a long
timeout, and the WebSockets of the live view stay subscribed: both would keep a server without
a graceful-shutdown timeout alive until their clients go away.
"""

from __future__ import annotations

import asyncio
import signal
import threading
import time
from pathlib import Path

import httpx
import pytest
import websockets

from tests.faults._harness import Server, add_user, enrol, load_study, login

STOP_WITHIN_S = 5.0
N_LONG_POLLS = 6
N_SOCKETS = 4

pytestmark = pytest.mark.slow


def _open_long_polls(server: Server, cookies: httpx.Cookies, session_id: int) -> list[object]:
    """Long polls in threads; each records its outcome (status code or exception type)."""
    outcomes: list[object] = []

    def poll() -> None:
        try:
            with httpx.Client(base_url=server.url, cookies=cookies, timeout=120) as client:
                response = client.get(
                    f"/api/sessions/{session_id}/wait",
                    params={"action": "finish_session", "timeout_s": 120},
                )
                outcomes.append(response.status_code)
        except httpx.HTTPError as error:
            outcomes.append(type(error).__name__)

    for _ in range(N_LONG_POLLS):
        threading.Thread(target=poll, daemon=True).start()
    return outcomes


async def _hold_sockets(server: Server, cookie: str, opened: threading.Event) -> int:
    """Open the live view's sockets, read until the server closes them; how many got data."""
    url = server.url.replace("http://", "ws://") + "/api/live/ws"
    sockets = [
        await websockets.connect(url, additional_headers={"Cookie": cookie}, open_timeout=10)
        for _ in range(N_SOCKETS)
    ]
    first = [await asyncio.wait_for(s.recv(), 5) for s in sockets]
    opened.set()

    async def drain(sock: websockets.ClientConnection) -> None:
        try:
            async for _message in sock:
                pass
        except websockets.ConnectionClosed:
            pass

    await asyncio.wait_for(asyncio.gather(*(drain(s) for s in sockets)), 30)
    return len(first)


@pytest.mark.parametrize(
    ("database", "workers"), [("sqlite_url", 1), ("postgres_url", 2)], ids=["sqlite-1", "pg-2"]
)
def test_sigterm_stops_the_server_with_open_long_polls_and_sockets(
    database: str, workers: int, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    url: str = request.getfixturevalue(database)
    load_study(url)
    add_user(url, "alice")
    server = Server(database_url=url, workdir=tmp_path, workers=workers)
    with server:
        client = httpx.Client(base_url=server.url, timeout=10)
        headers = login(client, "alice")
        participant = enrol(client, headers, "P01")
        session_id = participant["next_session_id"]
        cookie = "; ".join(f"{k}={v}" for k, v in client.cookies.items())

        outcomes = _open_long_polls(server, client.cookies, session_id)
        opened = threading.Event()
        socket_result: list[object] = []

        def sockets() -> None:
            try:
                socket_result.append(asyncio.run(_hold_sockets(server, cookie, opened)))
            except Exception as error:  # reported by the assertion below
                socket_result.append(error)
                opened.set()

        socket_thread = threading.Thread(target=sockets, daemon=True)
        socket_thread.start()
        assert opened.wait(20), "the live-view sockets did not open"
        time.sleep(1.0)  # the long polls are inside their wait now
        assert outcomes == [], f"a long poll ended before SIGTERM: {outcomes}"

        started = time.monotonic()
        server.signal(signal.SIGTERM)
        code = server.wait(STOP_WITHIN_S + 5)
        elapsed_s = time.monotonic() - started

        assert code is not None, f"still running {STOP_WITHIN_S + 5:g} s after SIGTERM"
        print(f"SIGTERM to exit: {elapsed_s:.2f} s")
        assert elapsed_s < STOP_WITHIN_S, f"SIGTERM took {elapsed_s:.1f} s:\n{server.log()}"
        # uvicorn re-raises the signal after its clean shutdown: -SIGTERM is a normal end.
        assert code in (0, -signal.SIGTERM), f"exit code {code}:\n{server.log()}"
        socket_thread.join(10)
        assert socket_result == [N_SOCKETS], socket_result
        deadline = time.monotonic() + 5
        while len(outcomes) < N_LONG_POLLS and time.monotonic() < deadline:
            time.sleep(0.1)
        # Every long poll was answered or cut: none is left hanging on a dead server.
        assert len(outcomes) == N_LONG_POLLS, outcomes
        assert "Application shutdown complete" in server.log()
        client.close()
