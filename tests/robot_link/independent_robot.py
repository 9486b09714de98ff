"""A robot written from docs/robot-protocol.md alone - it imports nothing of ``study_app``.

It is what a lab would write in front of its own base: a WebSocket server speaking the seven
commands and seven event kinds, with a scripted omni robot and a scripted person instead of
hardware. The crossing follows the document's "What the app checks": drive down the aisle,
step to the wall when the person is near, then slide along it (slide on) or wait (slide off),
turning 60 degrees just before the crossing (rotation on) or not at all, return to the middle
and stop at the far end of the aisle. It sends ``"metrics": null`` (the app computes them).

``Misbehaviour`` makes it break one rule of the document on purpose, for the fault tests.
Places and aisles come from the store's map file (data, not code), as a lab's robot knows its
own map.
"""

from __future__ import annotations

import asyncio
import hmac
import json
import math
import random
import threading
import time
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MAP_FILE = Path(__file__).parents[2] / "study_app" / "robot" / "maps" / "senft2020_store.toml"
TICK_S = 0.1
# The fields each command may carry besides type and id (the document: unknown ones refused).
FIELDS: dict[str, set[str]] = {
    "hello": {"protocol_version", "client_id", "client", "token"},
    "configure": {"condition"},
    "go_to": {"place"},
    "start_task": {"task_ref", "aisle", "robot_waits_at", "pedestrian", "faults", "seed"},
    "stop": set(),
    "heartbeat": set(),
    "resume": {"after_seq"},
}


@dataclass
class Misbehaviour:
    """Rules to break (all off: a robot that follows the document)."""

    nan_sample_at: int | None = None  # send NaN in this sample of each task (raw JSON NaN)
    absurd_sample_at: int | None = None  # x_m = 1e9 in this sample
    backwards_t_at: int | None = None  # t_s goes back 5 s at this sample
    wrong_condition_ack: bool = False  # configure ack echoes the other rotation
    early_task_done_after: int | None = None  # task_done after this many samples
    unknown_task_done: bool = False  # a task_done for a task nobody started, first task
    fault_at: int | None = None  # fault without task_ref at this sample (first task only)
    skip_seq_once: int = 0  # leave a gap of this many seq numbers once (replayable)
    lose_events_once: int = 0  # ... and cannot replay them (missed in the resume ack)
    partial_metrics: bool = False  # send three metrics instead of null
    realtime: bool = False  # not a rule broken: ticks 0.1 s apart, as a real robot drives
    # ... in the first task only, the later ones as fast as it can (for tests that need only
    # the first crossing in real time: a retried task's repeat need not take 15 s)
    realtime_first_task_only: bool = False
    # Not a rule broken either: what a real robot has (the document's "Putting a real robot
    # behind it"): person_truth null, people[] from a leg tracker - position noise with its
    # std, the track id changing now and then, a sighting missed for a few ticks, and nobody
    # seen once the person is behind the robot (its lasers look forward).
    people_only: bool = False
    token: str | None = None  # the shared secret hello must carry
    # Not rules broken either - the world breaking the link during the first task:
    freeze_at: int | None = None  # the whole robot process hangs at this sample ...
    freeze_s: float = 3.0  # ... for this long (then carries on, like SIGSTOP / SIGCONT)
    silent_at: int | None = None  # the current connection goes silent (a dead network)
    # A rule broken: the robot comes back from the freeze as another instance (a new
    # instance_id) and still replays the old task's events under the old task_ref.
    new_instance_after_freeze: bool = False


@dataclass
class _Client:
    ws: Any
    client_id: str
    delivering: bool = False
    queue: asyncio.Queue[str] = field(default_factory=asyncio.Queue)
    silent: bool = False  # nothing it is sent arrives (the network swallows it)


def _load_map() -> tuple[dict[str, tuple[float, float, float]], dict[str, dict[str, Any]]]:
    data = tomllib.loads(MAP_FILE.read_text(encoding="utf-8"))
    places = {
        name: (p["x_m"], p["y_m"], math.radians(p.get("heading_deg", 0.0)))
        for name, p in data["places"].items()
    }
    aisles = {a["name"]: a for a in data["aisles"]}
    return places, aisles


class IndependentRobot:
    """The server; `start` runs it in a thread of its own and returns the port."""

    def __init__(self, misbehaviour: Misbehaviour | None = None, *, port: int = 0) -> None:
        self.bad = misbehaviour or Misbehaviour()
        self.port = port
        self.instance_id = uuid.uuid4().hex
        self.places, self.aisles = _load_map()
        self.pose = list(self.places["top_of_left_aisle"])
        self.place: str | None = "top_of_left_aisle"
        self.condition: dict[str, bool] | None = None
        self.activity = "idle"
        self.task_ref: str | None = None
        self.clock_s = 0.0
        self.seq = 0
        self.log: list[tuple[int, str]] = []  # (seq, text): the replay buffer
        self.lost: set[int] = set()  # seq numbers it can never deliver
        self.client: _Client | None = None
        self.commands: list[str] = []
        self.tasks_run = 0
        self.samples_sent: dict[str, int] = {}  # telemetry events numbered per task_ref
        self._job: asyncio.Task[None] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._stop: asyncio.Event | None = None

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    # ------------------------------------------------------------------ life
    def start(self) -> IndependentRobot:
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        if not self._ready.wait(10):
            raise RuntimeError("the independent robot did not start")
        return self

    def stop(self) -> None:
        """Stop serving (again: nothing)."""
        if self._thread is None or not self._thread.is_alive():
            return
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10)

    def _run(self) -> None:
        asyncio.run(self._main())

    async def _main(self) -> None:
        from websockets.asyncio.server import serve

        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        async with serve(self._serve, "127.0.0.1", self.port, ping_interval=None) as server:
            self.port = server.sockets[0].getsockname()[1]
            self._ready.set()
            await self._stop.wait()
            if self._job is not None:
                self._job.cancel()

    # ------------------------------------------------------------------ state
    def state(self) -> dict[str, Any]:
        x, y, theta = self.pose
        return {
            "controller": "independent test robot",
            "instance_id": self.instance_id,
            "activity": self.activity,
            "busy": self.activity != "idle",
            "condition": self.condition,
            "place": self.place,
            "task_ref": self.task_ref,
            "pose": {"x_m": x, "y_m": y, "theta_rad": theta},
            "last_seq": self.seq,
        }

    def emit(self, kind: str, payload: dict[str, Any]) -> None:
        if self.bad.lose_events_once and self.seq >= 20:
            # Numbers a stretch of events it never keeps: they cannot be replayed.
            self.lost.update(range(self.seq + 1, self.seq + 1 + self.bad.lose_events_once))
            self.seq += self.bad.lose_events_once
            self.bad.lose_events_once = 0
        self.seq += 1
        text = self._text(kind, payload, self.seq)
        self.log.append((self.seq, text))
        if self.bad.skip_seq_once and self.seq > 20:
            # Kept in the buffer but left out of the live stream: a gap a resume can fill.
            self.bad.skip_seq_once -= 1
            return
        client = self.client
        if client is not None and client.delivering:
            client.queue.put_nowait(text)

    @staticmethod
    def _text(kind: str, payload: dict[str, Any], seq: int) -> str:
        # allow_nan stays True on purpose: the NaN misbehaviour sends it raw.
        return json.dumps({"type": "event", "kind": kind, "payload": payload, "seq": seq})

    # ------------------------------------------------------------------ connection
    async def _serve(self, ws: Any) -> None:
        try:
            first = json.loads(await asyncio.wait_for(ws.recv(), 5))
        except Exception:
            await ws.close()
            return
        reply_id = first.get("id") if isinstance(first, dict) else None
        problem = None
        if not isinstance(first, dict) or first.get("type") != "hello":
            problem = "the first message must be hello"
        elif first.get("protocol_version") != 1:
            problem = "protocol version 1 only"
        elif self.bad.token is not None and not hmac.compare_digest(
            str(first.get("token") or ""), self.bad.token
        ):
            problem = "wrong or missing token"
        elif self.client is not None and self.client.client_id != first.get("client_id"):
            problem = "another client is connected"
        if problem:
            await ws.send(
                json.dumps({"type": "ack", "id": reply_id, "ok": False, "error": problem})
            )
            await ws.close()
            return
        if self.client is not None:
            await self.client.ws.close()
        client = _Client(ws=ws, client_id=str(first["client_id"]))
        self.client = client
        await ws.send(
            json.dumps(
                {
                    "type": "ack",
                    "id": reply_id,
                    "ok": True,
                    "error": None,
                    "protocol": "study-app-robot",
                    "protocol_version": 1,
                    "instance_id": self.instance_id,
                    "state": self.state(),
                    "places": list(self.places),
                    "aisles": list(self.aisles),
                }
            )
        )
        writer = asyncio.get_running_loop().create_task(self._writer(client))
        try:
            async for raw in ws:
                await self._command(client, raw)
        except Exception:
            pass
        finally:
            writer.cancel()
            if self.client is client:
                self.client = None

    async def _writer(self, client: _Client) -> None:
        while True:
            text = await client.queue.get()
            if not client.silent:
                await client.ws.send(text)

    async def _reply(
        self, client: _Client, message_id: Any, ok: bool = True, **fields: Any
    ) -> None:
        error = fields.pop("error", None)
        if client.silent:
            return
        await client.ws.send(
            json.dumps({"type": "ack", "id": message_id, "ok": ok, "error": error, **fields})
        )

    async def _command(self, client: _Client, raw: Any) -> None:
        try:
            message = json.loads(raw)
            kind, message_id = message["type"], message["id"]
        except Exception:
            await self._reply(client, None, False, error="not a JSON command with type and id")
            return
        self.commands.append(kind)
        unknown = set(message) - {"type", "id"} - FIELDS.get(kind, set())
        if kind in FIELDS and unknown:
            await self._reply(client, message_id, False, error=f"unknown fields {sorted(unknown)}")
            return
        if kind == "heartbeat":
            await self._reply(client, message_id, state=self.state())
        elif kind == "resume":
            after = int(message.get("after_seq", 0))
            # Queued events would come again in the replay: drop them, ack, then replay.
            while not client.queue.empty():
                client.queue.get_nowait()
            missed = len([n for n in self.lost if n > after])
            self.lost = {n for n in self.lost if n <= after}
            replay = [text for seq, text in self.log if seq > after]
            # The ack first, then the replay, then live events: queued in one go, so that no
            # live event can slip in between (the document's order).
            ack = {"type": "ack", "id": message_id, "ok": True, "error": None}
            ack.update(replayed=len(replay), missed=missed, last_seq=self.seq)
            client.queue.put_nowait(json.dumps(ack))
            for text in replay:
                client.queue.put_nowait(text)
            client.delivering = True
        elif kind == "configure":
            condition = message["condition"]
            if self.activity == "task" and condition != self.condition:
                await self._reply(client, message_id, False, error="a task is running")
                return
            unchanged = condition == self.condition
            self.condition = dict(condition)
            echoed = dict(condition)
            if self.bad.wrong_condition_ack:
                echoed["rotation"] = not echoed["rotation"]
            await self._reply(client, message_id, condition=echoed, unchanged=unchanged)
            self.emit("condition_set", {"condition": self.condition, "label": ""})
        elif kind == "go_to":
            place = message.get("place")
            if place not in self.places or self.activity != "idle":
                await self._reply(client, message_id, False, error=f"cannot go to {place!r} now")
                return
            await self._reply(client, message_id, place=place)
            self._begin("going_to", self._drive_to(place))
        elif kind == "start_task":
            if self.condition is None or self.activity != "idle":
                await self._reply(client, message_id, False, error="configure first, and idle")
                return
            self.task_ref = message["task_ref"]
            await self._reply(client, message_id, task_ref=self.task_ref)
            self._begin("task", self._task(message["task_ref"], message["aisle"]))
        elif kind == "stop":
            was, ref = self.activity, self.task_ref
            if self._job is not None:
                self._job.cancel()
            self.activity, self.task_ref = "idle", None
            await self._reply(client, message_id, was=was, task_ref=ref)
            self.emit("stopped", {"task_ref": ref, "was": was, "reason": "stop command"})
        else:
            await self._reply(client, message_id, False, error=f"unknown command {kind!r}")

    def _begin(self, activity: str, job: Any) -> None:
        self.activity = activity
        self.place = None
        self._job = asyncio.get_running_loop().create_task(job)

    # ------------------------------------------------------------------ motion
    def _sample(
        self, *, vx: float, vy: float, omega: float, phase: str, **extra: Any
    ) -> dict[str, Any]:
        self.clock_s = round(self.clock_s + TICK_S, 3)
        x, y, theta = self.pose
        # The command is in the body frame (x forward, y left); the velocity in the world frame.
        body_vx = math.cos(theta) * vx + math.sin(theta) * vy
        body_vy = -math.sin(theta) * vx + math.cos(theta) * vy
        return {
            "t_s": self.clock_s,
            "robot_pose": {"x_m": x, "y_m": y, "theta_rad": theta},
            "robot_velocity": {"vx_mps": vx, "vy_mps": vy, "omega_radps": omega},
            "command": {"vx_mps": body_vx, "vy_mps": body_vy, "omega_radps": omega},
            "phase": phase,
            **extra,
        }

    def _move(self, vx: float, vy: float, omega: float) -> None:
        x, y, theta = self.pose
        self.pose = [x + vx * TICK_S, y + vy * TICK_S, theta + omega * TICK_S]

    async def _drive_to(self, place: str) -> None:
        gx, gy, gtheta = self.places[place]
        while True:
            x, y, _ = self.pose
            distance = math.hypot(gx - x, gy - y)
            if distance < 0.05:
                break
            speed = min(1.0, distance / TICK_S)
            vx, vy = speed * (gx - x) / distance, speed * (gy - y) / distance
            sample = self._sample(vx=vx, vy=vy, omega=0.0, phase="free")
            self.emit("telemetry", {"task_ref": None, "activity": "going_to", "sample": sample})
            self._move(vx, vy, 0.0)
            await asyncio.sleep(0)
        self.pose = [gx, gy, gtheta]
        self.activity, self.place = "idle", place
        x, y, theta = self.pose
        self.emit("arrived", {"place": place, "pose": {"x_m": x, "y_m": y, "theta_rad": theta}})

    async def _task(self, task_ref: str, aisle_name: str) -> None:
        condition = dict(self.condition or {})
        first_task = self.tasks_run == 0
        self.tasks_run += 1
        self.emit(
            "task_started", {"task_ref": task_ref, "aisle": aisle_name, "condition": condition}
        )
        aisle = self.aisles[aisle_name]
        x0 = float(aisle["top"][0])
        end_y = float(aisle["bottom"][1]) - 0.4  # the bottom_of_*_aisle place
        travel = -math.pi / 2  # the robot travels south, down the aisle
        person = {"x": x0 + 0.25, "y": end_y - 0.2, "vy": 1.0}
        wall_x = x0 - 0.2  # the robot steps to its right (west) wall
        samples = 0
        phase = "free"
        phase_t = 0.0
        yaw = 0.0  # body yaw relative to the direction of travel
        turned_side = 1.0  # towards the open side (east = counter-clockwise from south)
        rotation = "none"
        done = False
        noise = random.Random(self.tasks_run)
        while not done:
            x, y, _ = self.pose
            gap = y - person["y"]  # along the aisle, person ahead of the robot
            t_cross = gap / (person["vy"] + 0.3) if gap > 0 else None
            vx = vy = 0.0
            if phase in ("free", "approach"):
                vy = -0.5
                if gap < 3.5:
                    phase, phase_t = "slow_down", 0.0
            elif phase == "slow_down":
                vy = -0.3
                if phase_t >= 0.5:
                    phase, phase_t = "step", 0.0
            elif phase == "step":
                vy, vx = -0.3, (wall_x - x) / max(TICK_S, 1.0 - phase_t)
                if phase_t >= 1.0:
                    phase = "slide" if condition.get("slide") else "wait"
                    phase_t = 0.0
            elif phase in ("slide", "wait"):
                vy = -0.3 if phase == "slide" else 0.0
                if person["y"] > y + 0.6:
                    phase, phase_t = "pass", 0.0
            elif phase == "pass":
                vy = -0.3
                if phase_t >= 0.5:
                    phase, phase_t = "return", 0.0
            elif phase == "return":
                vy, vx = -0.3, (x0 - x) / max(TICK_S, 1.0 - phase_t)
                if phase_t >= 1.0:
                    phase, phase_t = "free_after", 0.0
            elif phase == "free_after":
                vy = -0.5
                if y <= end_y:
                    done = True
            omega = 0.0
            if condition.get("rotation"):
                # Just in time: 60 deg reached about half a second before the crossing.
                if (
                    rotation == "none"
                    and phase in ("step", "slide", "wait")
                    and t_cross is not None
                    and t_cross < 1.6
                ):
                    rotation = "rotating"
                if rotation == "rotating":
                    omega = turned_side * 1.2
                    if abs(yaw) + 0.12 >= math.radians(60):
                        rotation = "rotated"
                if rotation == "rotated" and phase in ("return", "free_after"):
                    rotation = "unwinding"
                if rotation == "unwinding":
                    omega = -turned_side * 1.2
                    if abs(yaw) <= 0.12:
                        rotation, omega = "none", 0.0
                        yaw = 0.0
                        self.pose[2] = travel
            sample = self._sample(
                vx=vx,
                vy=vy,
                omega=omega,
                phase="free" if phase == "free_after" else phase,
                rotation_state=rotation,
                t_cross_s=t_cross,
                step_side="right" if phase not in ("free", "approach") else None,
                people=self._tracked(person, gap, samples, noise),
                person_truth=None
                if self.bad.people_only
                else {
                    "x_m": person["x"],
                    "y_m": person["y"],
                    "heading_rad": math.pi / 2,
                    "vx_mps": 0.0,
                    "vy_mps": person["vy"],
                    "shoulder_turn_rad": 0.5 if abs(gap) < 1.0 else 0.0,
                },
                tracking_lost=False,
                localisation_jump=False,
            )
            samples += 1
            sample = self._break_sample(sample, samples)
            self.emit("telemetry", {"task_ref": task_ref, "activity": "task", "sample": sample})
            self.samples_sent[task_ref] = samples
            if first_task and self.bad.freeze_at == samples:
                # The whole process hangs (its event loop blocked): no replies, no events.
                time.sleep(self.bad.freeze_s)
                if self.bad.new_instance_after_freeze:
                    self.instance_id = uuid.uuid4().hex
            if first_task and self.bad.silent_at == samples and self.client is not None:
                self.client.silent = True
            if first_task and self.bad.fault_at == samples:
                self.emit("fault", {"message": "bumper pressed: the robot stopped"})
                self.activity, self.task_ref = "idle", None
                return
            if self.bad.early_task_done_after == samples:
                break
            if first_task and self.bad.unknown_task_done and samples == 10:
                self.emit("task_done", {"task_ref": "task-99999", "samples": 10, "metrics": None})
            self._move(vx, vy, omega)
            yaw += omega * TICK_S
            person["y"] += person["vy"] * TICK_S
            phase_t += TICK_S
            if self.bad.realtime and (first_task or not self.bad.realtime_first_task_only):
                await asyncio.sleep(TICK_S)
            elif samples % 20 == 0:
                await asyncio.sleep(0)
        # At the end of the aisle: stopped, facing along it (the app's "reached the goal").
        self.pose[2] = travel
        final = self._sample(vx=0.0, vy=0.0, omega=0.0, phase="idle")
        samples += 1
        self.emit("telemetry", {"task_ref": task_ref, "activity": "task", "sample": final})
        self.samples_sent[task_ref] = samples
        metrics = None
        if self.bad.partial_metrics:
            metrics = {"collision": False, "reached_goal": True, "crossing_s": 1.0}
        self.activity, self.task_ref = "idle", None
        self.emit(
            "task_done",
            {
                "task_ref": task_ref,
                "aisle": aisle_name,
                "condition": condition,
                "samples": samples,
                "duration_s": round(samples * TICK_S, 3),
                "metrics": metrics,
            },
        )

    def _tracked(
        self, person: dict[str, float], gap: float, number: int, noise: random.Random
    ) -> list[dict[str, Any]]:
        """The people tracker's view of the scripted person (see ``people_only``)."""
        if not self.bad.people_only:
            return [
                {
                    "track_id": 1,
                    "x_m": person["x"],
                    "y_m": person["y"],
                    "vx_mps": 0.0,
                    "vy_mps": person["vy"],
                    "position_std_m": 0.05,
                }
            ]
        if gap < -0.3 or number % 17 in (5, 6, 7):
            return []  # behind the robot, or missed for 0.3 s
        return [
            {
                "track_id": 100 + number // 25,  # a new id every 2.5 s
                "x_m": person["x"] + noise.gauss(0.0, 0.03),
                "y_m": person["y"] + noise.gauss(0.0, 0.03),
                "vx_mps": noise.gauss(0.0, 0.05),
                "vy_mps": person["vy"] + noise.gauss(0.0, 0.05),
                "position_std_m": 0.04,
                "time_since_detection_s": 0.0,
            }
        ]

    def _break_sample(self, sample: dict[str, Any], number: int) -> dict[str, Any]:
        if self.bad.nan_sample_at == number:
            sample["robot_velocity"]["vx_mps"] = float("nan")
        if self.bad.absurd_sample_at == number:
            sample["robot_pose"]["x_m"] = 1e9
        if self.bad.backwards_t_at == number:
            sample["t_s"] = round(sample["t_s"] - 5.0, 3)
        return sample
