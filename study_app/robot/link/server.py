"""The robot controller's WebSocket server (``study-app robot --port 8765``).

`ControllerServer` puts a controller (``command_controller.CommandController``) on a WebSocket: one
client at a time, hello handshake with the protocol version, replies ahead of events, and a replay
buffer so that a client that drops and comes back gets what it missed (the task keeps running while
nobody is connected). A lab replaces the simulated controller with its real robot by speaking the
same messages (``docs/robot-protocol.md``).
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import ipaddress
import logging
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from study_app.json_values import json_safe
from study_app.robot.link import messages as m
from study_app.robot.link.command_controller import CommandController

logger = logging.getLogger(__name__)


# ------------------------------------------------------------------------------------ server
@dataclass(frozen=True, slots=True)
class ServerConfig:
    """Timing of the WebSocket front."""

    hello_timeout_s: float = 5.0
    # A client silent for this long (no heartbeat) is dropped; another client may then connect.
    client_timeout_s: float = 3.0
    replay_buffer_events: int = 20_000
    # The shared secret a client must send in hello. None: no secret, and then only clients
    # on this machine (loopback addresses) are served - safe by default.
    token: str | None = None

    def __post_init__(self) -> None:
        if self.hello_timeout_s <= 0 or self.client_timeout_s <= 0:
            raise ValueError("ServerConfig: timeouts must be > 0")
        if self.replay_buffer_events < 1:
            raise ValueError("ServerConfig.replay_buffer_events must be >= 1")
        if self.token is not None and not self.token:
            raise ValueError("ServerConfig.token must not be empty (None = no token)")


def peer_of(ws: Any) -> str:
    """The client's address as ``host:port`` (for the log)."""
    address = getattr(ws, "remote_address", None)
    if isinstance(address, tuple) and len(address) >= 2:
        return f"{address[0]}:{address[1]}"
    return "unknown peer"


def is_loopback(ws: Any) -> bool:
    """True when the client connects from this machine (127.0.0.0/8, ::1)."""
    address = getattr(ws, "remote_address", None)
    host = address[0] if isinstance(address, tuple) and address else None
    if not isinstance(host, str):
        return False
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        return False
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip.is_loopback


def check_credentials(ws: Any, token_sent: str | None, token: str | None) -> str | None:
    """Why a client may not connect (None: it may). See "Authentication" in the document."""
    if token is None:
        if is_loopback(ws):
            return None
        return (
            "hello: this controller has no token set and only serves clients on its own "
            "machine; start it with --token (or STUDY_APP_ROBOT_TOKEN) and give the app the "
            "same STUDY_APP_ROBOT_TOKEN"
        )
    if token_sent is None:
        return "hello: this controller needs a token; set STUDY_APP_ROBOT_TOKEN in the app"
    if not hmac.compare_digest(token_sent.encode(), token.encode()):
        return "hello: wrong token; the app's STUDY_APP_ROBOT_TOKEN differs from the robot's"
    return None


@dataclass
class _Connection:
    ws: Any
    number: int
    client_id: str
    client: str
    last_heard: float
    replies: deque[str] = field(default_factory=deque)
    events: deque[str] = field(default_factory=deque)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    delivering: bool = False
    commands: int = 0
    first_commands: list[str] = field(default_factory=list)

    def send_reply(self, message: dict[str, Any]) -> None:
        self.replies.append(m.encode(json_safe(message)))
        self.wake.set()

    def send_event(self, text: str) -> None:
        self.events.append(text)
        self.wake.set()

    def info(self) -> dict[str, Any]:
        return {
            "number": self.number,
            "client_id": self.client_id,
            "client": self.client,
            "commands": self.commands,
            "first_commands": list(self.first_commands),
        }


class ControllerServer:
    """A `CommandController` (or anything with its ``handle/state/subscribe`` methods) on a
    WebSocket, one client at a time.

    Every connection starts with ``hello`` (protocol version, client id). A second client is
    refused while the first is alive; the same client id reconnecting, or any client after
    the first has been silent for ``client_timeout_s``, takes over. Events are numbered and
    kept in a replay buffer; a client receives them only after ``resume`` (with the last
    ``seq`` it saw), so a reconnecting client first re-sends its condition and then gets what
    happened while it was away, in order.
    """

    def __init__(self, controller: CommandController, *, config: ServerConfig | None = None):
        self.controller = controller
        self.config = config or ServerConfig()
        self._buffer: deque[tuple[int, str]] = deque(maxlen=self.config.replay_buffer_events)
        self._active: _Connection | None = None
        self._connections = 0
        self._server: Any = None
        controller.subscribe(self._on_event)

    # ------------------------------------------------------------------------ events
    def _on_event(self, message: dict[str, Any]) -> None:
        text = m.encode(json_safe(message))
        self._buffer.append((message["seq"], text))
        active = self._active
        if active is not None and active.delivering:
            active.send_event(text)

    def _replay(self, conn: _Connection, after_seq: int) -> dict[str, Any]:
        # What was queued but not sent yet is in the buffer too: drop it, so that after the
        # ack the client receives the events after ``after_seq`` once each, in order.
        conn.events.clear()
        first_kept = self._buffer[0][0] if self._buffer else self.controller.last_seq + 1
        replayed = 0
        for seq, text in self._buffer:
            if seq > after_seq:
                conn.send_event(text)
                replayed += 1
        conn.delivering = True
        missed = max(0, first_kept - after_seq - 1) if after_seq < first_kept else 0
        return {"replayed": replayed, "missed": missed, "last_seq": self.controller.last_seq}

    # ------------------------------------------------------------------------ serving
    async def start(self, host: str, port: int) -> int:
        """Listen on ``host:port`` (port 0 = any free port); return the port."""
        from websockets.asyncio.server import serve

        await self.controller.start()
        self._server = await serve(
            self._handle,
            host,
            port,
            ping_interval=None,  # the protocol's heartbeats do this job
            close_timeout=1.0,
            max_size=m.MAX_MESSAGE_BYTES,
        )
        sockets = list(self._server.sockets)
        return int(sockets[0].getsockname()[1]) if sockets else port

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None
        await self.controller.close()

    async def _send_and_close(self, ws: Any, reply: dict[str, Any], code: int) -> None:
        with contextlib.suppress(Exception):
            await ws.send(m.encode(reply))
            await ws.close(code=code, reason=str(reply.get("error", ""))[:120])

    async def _handshake(self, ws: Any) -> _Connection | None:
        from websockets.exceptions import ConnectionClosed

        try:
            raw = await asyncio.wait_for(ws.recv(), self.config.hello_timeout_s)
        except TimeoutError:
            await self._send_and_close(
                ws,
                m.error_reply(
                    None, f"no hello within {self.config.hello_timeout_s:.0f} s; closing"
                ),
                1008,
            )
            return None
        except ConnectionClosed:
            return None
        try:
            hello = m.parse_command(raw)
        except m.MessageError as exc:
            logger.warning("refused a connection from %s: %s", peer_of(ws), exc)
            await self._send_and_close(ws, m.error_reply(exc.message_id, str(exc)), 1008)
            return None
        if hello.type != "hello":
            problem = f"the first message must be 'hello', got '{hello.type}'"
            logger.warning("refused a connection from %s: %s", peer_of(ws), problem)
            await self._send_and_close(ws, m.error_reply(hello.id, problem), 1008)
            return None
        refusal = check_credentials(ws, hello.token, self.config.token)
        if refusal is not None:
            logger.warning("refused a connection from %s: %s", peer_of(ws), refusal)
            await self._send_and_close(ws, m.error_reply(hello.id, refusal), 1008)
            return None
        if hello.protocol_version != m.PROTOCOL_VERSION:
            problem = (
                f"hello: protocol version {hello.protocol_version} is not supported; this "
                f"controller speaks version {m.PROTOCOL_VERSION}"
            )
            logger.warning("refused a connection from %s: %s", peer_of(ws), problem)
            await self._send_and_close(ws, m.error_reply(hello.id, problem), 1002)
            return None
        now = time.monotonic()
        active = self._active
        if active is not None:
            silent_s = now - active.last_heard
            if active.client_id != hello.client_id and silent_s < self.config.client_timeout_s:
                problem = (
                    f"another client ({active.client or active.client_id}) is connected; "
                    "the controller serves one client at a time"
                )
                logger.warning("refused a connection from %s: %s", peer_of(ws), problem)
                await self._send_and_close(ws, m.error_reply(hello.id, problem), 1013)
                return None
            logger.info("connection %d replaced by a new connection", active.number)
            self._active = None
            with contextlib.suppress(Exception):
                await asyncio.wait_for(active.ws.close(1001, "replaced by a new connection"), 1.0)
        self._connections += 1
        conn = _Connection(
            ws=ws,
            number=self._connections,
            client_id=hello.client_id,
            client=hello.client,
            last_heard=now,
        )
        self._active = conn
        logger.info(
            "connection %d: client %s (%s)", conn.number, hello.client_id, hello.client or "-"
        )
        conn.send_reply(
            m.ack(
                hello.id,
                protocol=m.PROTOCOL_NAME,
                protocol_version=m.PROTOCOL_VERSION,
                protocol_revision=m.PROTOCOL_REVISION,
                instance_id=self.controller.instance_id,
                connection=conn.number,
                state=self.controller.state(),
                places=list(self.controller.world.place_names),
                aisles=list(self.controller.world.aisle_names),
            )
        )
        return conn

    async def _writer(self, conn: _Connection) -> None:
        # Replies go ahead of queued events, so a flood of telemetry never delays an ack.
        while True:
            await conn.wake.wait()
            conn.wake.clear()
            while conn.replies or conn.events:
                text = conn.replies.popleft() if conn.replies else conn.events.popleft()
                await conn.ws.send(text)

    async def _watchdog(self, conn: _Connection) -> None:
        while True:
            await asyncio.sleep(0.25)
            if time.monotonic() - conn.last_heard > self.config.client_timeout_s:
                logger.info("connection %d: client silent, dropping it", conn.number)
                conn.ws.transport.abort()
                return

    def _dispatch(self, conn: _Connection, raw: str | bytes) -> None:
        try:
            command = m.parse_command(raw)
        except m.MessageError as exc:
            logger.warning("connection %d: refused a message: %s", conn.number, exc)
            conn.send_reply(m.error_reply(exc.message_id, str(exc)))
            return
        conn.commands += 1
        if len(conn.first_commands) < 10:
            conn.first_commands.append(command.type)
        if command.type == "hello":
            conn.send_reply(
                m.error_reply(command.id, "hello: already said hello on this connection")
            )
        elif command.type == "resume":
            conn.send_reply(m.ack(command.id, **self._replay(conn, command.after_seq)))
        elif command.type == "heartbeat":
            state = self.controller.state()
            state["connection"] = conn.info()
            conn.send_reply(m.ack(command.id, state=state))
        else:
            reply = self.controller.handle(command)
            logger.info(
                "connection %d: %s -> %s",
                conn.number,
                command.type,
                "ok" if reply["ok"] else reply["error"],
            )
            conn.send_reply(reply)

    async def _handle(self, ws: Any) -> None:
        from websockets.exceptions import ConnectionClosed

        conn = await self._handshake(ws)
        if conn is None:
            return
        loop = asyncio.get_running_loop()
        helpers = [loop.create_task(self._writer(conn)), loop.create_task(self._watchdog(conn))]
        try:
            async for raw in ws:
                conn.last_heard = time.monotonic()
                self._dispatch(conn, raw)
        except ConnectionClosed:
            pass
        finally:
            for helper in helpers:
                helper.cancel()
            for helper in helpers:
                with contextlib.suppress(asyncio.CancelledError, ConnectionClosed, Exception):
                    await helper
            if self._active is conn:
                self._active = None
                logger.info(
                    "connection %d closed; %s",
                    conn.number,
                    "task keeps running, events are buffered" if self.controller.busy else "idle",
                )
