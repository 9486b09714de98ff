"""Test helpers: the real ``study-app robot`` process, a proxy that breaks the network, events."""

from __future__ import annotations

import asyncio
import os
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from study_app.robot.link.interface import RobotEvent

READY = re.compile(r"listening on ws://([\d.]+):(\d+)")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def study_app_command() -> list[str]:
    script = Path(sys.executable).with_name("study-app")
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", "study_app.cli.main"]


class RobotServerProcess:
    """``study-app robot`` in a subprocess on 127.0.0.1."""

    def __init__(self, *, fast: bool = True, seed: int = 0, token: str | None = None) -> None:
        self.fast = fast
        self.seed = seed
        self.token = token
        self.port: int | None = None
        self.proc: subprocess.Popen[str] | None = None
        self._log: Any = None

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def start(self, port: int | None = None, *, timeout_s: float = 20.0) -> RobotServerProcess:
        port = self.port if port is None else port
        args = [
            *study_app_command(),
            "robot",
            "--host",
            "127.0.0.1",
            "--port",
            str(port or 0),
            "--fast" if self.fast else "--realtime",
            "--seed",
            str(self.seed),
            "-v",
            *(["--token", self.token] if self.token else []),
        ]
        # stderr to a file: an unread pipe would fill up and block the server's logging.
        # One file for all runs of this server (restarts append); closed in stop().
        if self._log is None:
            # Append mode: the child shares the file offset with our reads.
            self._log = tempfile.TemporaryFile(mode="a+")  # noqa: SIM115
        self.proc = subprocess.Popen(
            args,
            stdout=subprocess.PIPE,
            stderr=self._log,
            text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
        deadline = time.monotonic() + timeout_s
        assert self.proc.stdout is not None
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"study-app robot exited: {self.log()}")
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if ready:
                line = self.proc.stdout.readline()
                match = READY.search(line)
                if match:
                    self.port = int(match.group(2))
                    return self
        raise RuntimeError("study-app robot did not say it was listening")

    def signal(self, signum: int) -> None:
        assert self.proc is not None
        self.proc.send_signal(signum)

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)

    def restart(self) -> RobotServerProcess:
        """Start again on the same port (after `kill`)."""
        self._close_pipes()
        return self.start(self.port)

    def log(self) -> str:
        """What the server wrote on stderr so far."""
        if self._log is None or self._log.closed:
            return ""
        self._log.seek(0)
        return self._log.read()

    def _close_pipes(self) -> None:
        if self.proc is not None and self.proc.stdout is not None:
            self.proc.stdout.close()

    def stop(self) -> str:
        """Stop gracefully (SIGTERM); return what the server logged on stderr."""
        if self.proc is None:
            return ""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGCONT)  # in case a test left it stopped
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        stderr = self.log()
        self._close_pipes()
        if self._log is not None:
            self._log.close()
            self._log = None
        return stderr


class FlakyProxy:
    """A TCP proxy between client and controller that can cut or silently swallow traffic."""

    def __init__(self, target_port: int) -> None:
        self.target_port = target_port
        self.port: int | None = None
        self._server: asyncio.Server | None = None
        self._links: list[dict[str, Any]] = []
        self.connections = 0

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    async def start(self) -> FlakyProxy:
        self._server = await asyncio.start_server(self._handle, "127.0.0.1", 0)
        self.port = self._server.sockets[0].getsockname()[1]
        return self

    async def close(self) -> None:
        self.cut()
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()

    def black_hole(self) -> None:
        """Swallow everything on the current connections without closing them (a dead
        network); new connections work."""
        for link in self._links:
            link["black_hole"] = True

    def cut(self) -> None:
        """Close the current connections at once."""
        for link in self._links:
            for writer in link["writers"]:
                writer.transport.abort()
        self._links.clear()

    async def _handle(self, client_r: asyncio.StreamReader, client_w: asyncio.StreamWriter) -> None:
        self.connections += 1
        try:
            server_r, server_w = await asyncio.open_connection("127.0.0.1", self.target_port)
        except OSError:
            client_w.transport.abort()
            return
        link: dict[str, Any] = {"black_hole": False, "writers": [client_w, server_w]}
        self._links.append(link)

        async def pipe(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            try:
                while data := await reader.read(65536):
                    if not link["black_hole"]:
                        writer.write(data)
                        await writer.drain()
            except (ConnectionError, OSError):
                pass
            finally:
                if not link["black_hole"]:
                    writer.transport.abort()

        await asyncio.gather(pipe(client_r, server_w), pipe(server_r, client_w))


async def next_event(
    events: Any, kinds: set[str] | str, *, timeout_s: float, keep: list[RobotEvent] | None = None
) -> RobotEvent:
    """The next event of one of ``kinds`` (others are appended to ``keep``)."""
    wanted = {kinds} if isinstance(kinds, str) else kinds
    deadline = asyncio.get_running_loop().time() + timeout_s
    while True:
        remaining = deadline - asyncio.get_running_loop().time()
        if remaining <= 0:
            raise TimeoutError(f"no {sorted(wanted)} event within {timeout_s} s")
        event = await asyncio.wait_for(anext(events), remaining)
        if event.kind in wanted:
            return event
        if keep is not None:
            keep.append(event)


def run(coro: Any, *, timeout_s: float = 60.0) -> Any:
    """Run one async test body with an overall timeout."""

    async def guarded() -> Any:
        return await asyncio.wait_for(coro, timeout_s)

    return asyncio.run(guarded())


def measured_metrics(samples: list[Any], *, aisle: str, condition: Any) -> Any:
    """The crossing metrics of a task as the app measures them from its telemetry (the robot's
    ``task_done`` sends none: ``services.robot_link.normalise_task_done``), on the paper's
    store with the default robot."""
    from study_app.robot.metrics import crossing_metrics
    from study_app.robot.params import RobotParams
    from study_app.robot.world import load_world

    planner = condition.params(RobotParams()).planner
    return crossing_metrics(
        samples,
        world=load_world("senft2020_store"),
        aisle=aisle,
        condition=condition,
        robot_radius_m=RobotParams().body.footprint_radius_m,
        rotation_angle_deg=planner.rotation_angle_deg,
        rotation_enabled=planner.rotation_enabled,
    )
