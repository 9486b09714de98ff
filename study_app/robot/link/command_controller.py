"""The robot side of the protocol: `CommandController` turns commands into backend calls.

It drives one robot backend - any object that satisfies `study_app.robot.backend.RobotBackend`:
the store simulator (``sim.simulator.StoreSimulation``), the ROS 2 adapter
(``ros2.backend.Ros2Backend``, through ``ros2.controller.Ros2Controller``) or a lab's own
bridge - and runs its 10 Hz loop as an asyncio task, in real time (the dashboard's live view)
or as fast as possible (rehearsals, tests). It takes validated commands
(``study_app.robot.link.messages``) and returns reply dicts; what happens later goes to its
listeners as numbered events. The in-process robot (``link.transports.in_process``) uses it
directly; ``link.server.ControllerServer`` puts it on a WebSocket.

It does not measure the crossing: ``task_done`` carries ``metrics: null`` and the app computes
the metrics once, from the telemetry it stored (``services.robot_link.normalise_task_done``),
exactly as it does for a lab's robot that sends none.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from study_app.robot.backend import RobotBackend
from study_app.robot.link import messages as m
from study_app.robot.link.interface import TaskSpec
from study_app.robot.params import RobotParams
from study_app.robot.types import Condition, Pose, TelemetrySample
from study_app.robot.world import World

logger = logging.getLogger(__name__)

EventListener = Callable[[dict[str, Any]], None]


@dataclass(frozen=True, slots=True)
class ControllerConfig:
    """Timing of the command controller."""

    realtime: bool = True
    # Simulated seconds after which a task that has not finished is abandoned.
    task_timeout_s: float = 120.0
    go_to_timeout_s: float = 120.0
    # How close (m) the robot must be to ``robot_waits_at`` for a task to start.
    start_place_tolerance_m: float = 0.5
    # In fast mode, yield to the event loop every this many ticks.
    fast_ticks_per_yield: int = 1

    def __post_init__(self) -> None:
        if self.task_timeout_s <= 0 or self.go_to_timeout_s <= 0:
            raise ValueError("ControllerConfig: timeouts must be > 0")
        if self.start_place_tolerance_m <= 0:
            raise ValueError("ControllerConfig.start_place_tolerance_m must be > 0")
        if self.fast_ticks_per_yield < 1:
            raise ValueError("ControllerConfig.fast_ticks_per_yield must be >= 1")


class CommandController:
    """A robot backend commanded by protocol messages.

    Parameters
    ----------
    backend
        The robot to drive (`RobotBackend`): the simulator, the ROS 2 adapter, a lab's bridge.
    world, params
        The store and the robot's parameters (a protocol's ``[robot]`` section).
    kind
        What the heartbeat state calls this controller (``"simulated"``, ``"ros2"``, ...).
    config
        Real time or as fast as possible, timeouts.
    clock
        The robot's clock (seconds) that real-time ticks are ``1 / rate_hz`` apart on: the ROS
        node with ``use_sim_time`` passes ``/clock``'s time, so a simulation running at half
        speed gets its ticks at half the wall rate. Default: the event loop's (wall) clock.
    """

    def __init__(
        self,
        *,
        backend: RobotBackend,
        world: World,
        params: RobotParams,
        kind: str,
        config: ControllerConfig | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        self._clock = clock
        self.world = world
        self.params = params
        self.kind = kind
        self.config = config or ControllerConfig()
        self.instance_id = uuid.uuid4().hex
        self._backend: RobotBackend = backend
        self._tick_s = 1.0 / params.planner.rate_hz
        self._condition: Condition | None = None
        self._condition_wire: dict[str, Any] | None = None  # as configure gave it (echoed)
        self._activity = "idle"  # idle | going_to | task
        self._place: str | None = None  # last place reached
        self._goal_place: str | None = None
        self._task: TaskSpec | None = None
        # the robot time of the activity's first sample (None until it comes): a timeout
        # counts from there, not from the last sample of the one before, which may be long
        # gone (the node idle for minutes, a /clock that starts at 1000 s)
        self._activity_started_s: float | None = None
        self._last_sample: TelemetrySample | None = None
        self._seq = 0
        self._listeners: list[EventListener] = []
        self._wake = asyncio.Event()
        self._loop_task: asyncio.Task[None] | None = None
        self._tasks_done = 0
        self._place = self._place_here()

    def _place_here(self, tolerance_m: float = 0.1) -> str | None:
        """The named place the robot stands on, if any."""
        pose = self._robot_pose()
        for name in self.world.place_names:
            if self.world.place(name).pose.distance_to(pose) <= tolerance_m:
                return name
        return None

    # ------------------------------------------------------------------ lifecycle and events
    async def start(self) -> None:
        """Start the 10 Hz loop (idle until a command gives it something to do)."""
        if self._loop_task is None:
            self._loop_task = asyncio.get_running_loop().create_task(self._run())

    async def close(self) -> None:
        """Stop the loop."""
        if self._loop_task is not None:
            self._loop_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._loop_task
            self._loop_task = None

    def subscribe(self, listener: EventListener) -> None:
        """Call ``listener(event_message)`` for every event from now on."""
        self._listeners.append(listener)

    def unsubscribe(self, listener: EventListener) -> None:
        with contextlib.suppress(ValueError):
            self._listeners.remove(listener)

    @property
    def last_seq(self) -> int:
        return self._seq

    def _emit(self, kind: str, payload: dict[str, Any]) -> None:
        self._seq += 1
        message = m.event_message(kind, payload, self._seq)
        for listener in list(self._listeners):
            try:
                listener(message)
            except Exception:  # a broken listener must not stop the robot
                logger.exception("robot event listener failed")

    # ---------------------------------------------------------------------------- state
    @property
    def busy(self) -> bool:
        return self._activity != "idle"

    def state(self) -> dict[str, Any]:
        """What the controller is doing (the body of heartbeat replies)."""
        sample = self._last_sample
        return {
            "controller": self.kind,
            "instance_id": self.instance_id,
            "world": self.world.name,
            "realtime": self.config.realtime,
            "condition": self._condition_wire,
            "activity": self._activity,
            "busy": self.busy,
            "place": self._place,
            "goal_place": self._goal_place,
            "task_ref": None if self._task is None else self._task.task_ref,
            "pose": self._robot_pose().to_dict(),
            "phase": None if sample is None else sample.phase,
            "sim_time_s": None if sample is None else sample.t_s,
            "tasks_done": self._tasks_done,
            "last_seq": self._seq,
        }

    def _robot_pose(self) -> Pose:
        pose: Pose = self._backend.robot_pose
        return pose

    # ------------------------------------------------------------------------- commands
    def handle(self, command: Any) -> dict[str, Any]:
        """Carry out one validated command; return its reply (``ok`` true or false)."""
        handlers: dict[str, Callable[[Any], dict[str, Any]]] = {
            "configure": self._configure,
            "go_to": self._go_to,
            "start_task": self._start_task,
            "stop": self._stop,
            "heartbeat": self._heartbeat,
        }
        handler = handlers.get(command.type)
        if handler is None:
            return m.error_reply(command.id, f"{command.type}: not a controller command")
        try:
            return handler(command)
        except ValueError as exc:
            return m.error_reply(command.id, f"{command.type}: {exc}")

    def _configure(self, command: m.Configure) -> dict[str, Any]:
        condition = command.condition.to_condition()
        if condition != self._condition:
            # a drive under way was planned with the old condition (a go_to or a goal_pose
            # drive too): a change would show half of each
            if self._activity == "task":
                raise ValueError(
                    f"cannot change the condition while task {self._task_ref()!r} is running; "
                    "send stop first"
                )
            if self._activity == "going_to" and self._condition is not None:
                where = "a goal pose" if self._goal_place is None else repr(self._goal_place)
                raise ValueError(
                    f"cannot change the condition while the robot is going to {where}; "
                    "send stop first"
                )
        unchanged = condition == self._condition
        # the backend first: overrides its own parameters cannot take (a cross-field check
        # of a lab's robot) are refused before anything changes here
        self._backend.set_condition(condition)
        self._condition = condition
        self._condition_wire = wire = command.condition.wire()
        self._emit("condition_set", {"condition": wire, "label": condition.label})
        return m.ack(command.id, condition=wire, unchanged=unchanged)

    def _task_ref(self) -> str | None:
        return None if self._task is None else self._task.task_ref

    def _refuse_if_busy(self) -> None:
        if self._activity == "task":
            raise ValueError(f"busy: task {self._task_ref()!r} is running; send stop first")
        if self._activity == "going_to":
            raise ValueError(f"busy: the robot is going to {self._goal_place!r}; send stop first")

    def _go_to(self, command: m.GoTo) -> dict[str, Any]:
        self._refuse_if_busy()
        if command.place not in self.world.place_names:
            raise ValueError(
                f"unknown place {command.place!r}; the map has {', '.join(self.world.place_names)}"
            )
        self._backend.go_to(command.place)
        self._activity = "going_to"
        self._goal_place = command.place
        self._place = None
        self._activity_started_s = None
        self._wake.set()
        return m.ack(command.id, place=command.place)

    def _start_task(self, command: m.StartTask) -> dict[str, Any]:
        self._refuse_if_busy()
        if self._condition is None:
            raise ValueError("no condition is set; send configure first")
        task = command.to_task_spec()
        if task.aisle not in self.world.aisle_names:
            raise ValueError(
                f"unknown aisle {task.aisle!r}; the map has {', '.join(self.world.aisle_names)}"
            )
        if task.robot_waits_at not in self.world.place_names:
            raise ValueError(f"unknown place {task.robot_waits_at!r} in robot_waits_at")
        place = self.world.place(task.robot_waits_at).pose
        distance_m = place.distance_to(self._robot_pose())
        if distance_m > self.config.start_place_tolerance_m:
            raise ValueError(
                f"the robot is {distance_m:.1f} m from {task.robot_waits_at!r}; "
                f"send go_to {task.robot_waits_at!r} first"
            )
        self._backend.start_commanded_task(
            aisle=task.aisle, pedestrian=task.pedestrian, faults=task.faults
        )
        self._task = task
        self._activity = "task"
        self._place = None
        self._activity_started_s = None
        self._emit(
            "task_started",
            {
                "task_ref": task.task_ref,
                "aisle": task.aisle,
                "condition": self._condition_wire,
            },
        )
        self._wake.set()
        return m.ack(command.id, task_ref=task.task_ref)

    def _halt_backend(self) -> None:
        """Stop the robot where it is and end its task or navigation."""
        self._backend.stop()

    def _stop(self, command: m.Stop) -> dict[str, Any]:
        was = self._activity
        task_ref = self._task_ref()
        self._halt_backend()
        self._activity = "idle"
        self._task = None
        self._goal_place = None
        self._emit("stopped", {"task_ref": task_ref, "was": was, "reason": "stop command"})
        return m.ack(command.id, was=was, task_ref=task_ref)

    def _heartbeat(self, command: m.Heartbeat) -> dict[str, Any]:
        return m.ack(command.id, state=self.state())

    # ------------------------------------------------------------------------------ loop
    async def _run(self) -> None:
        loop = asyncio.get_running_loop()
        now = self._clock or loop.time
        next_tick = now()
        ticks = 0
        while True:
            if not self.busy:
                self._wake.clear()
                await self._wake.wait()
                next_tick = now()
                continue
            try:
                self._tick()
            except Exception as exc:  # report, abandon the activity, keep serving
                logger.exception("robot backend step failed")
                task_ref = self._task_ref()
                self._activity = "idle"
                self._task = None
                self._emit(
                    "fault", {"message": f"the robot backend failed: {exc}", "task_ref": task_ref}
                )
            ticks += 1
            if self.config.realtime:
                next_tick += self._tick_s
                if now() > next_tick:
                    # late (a stall, a loaded machine): never catch up with a burst of ticks -
                    # each command is planned for one tick's time, and sent 40 ms apart they
                    # would break the base's acceleration limit
                    next_tick = now()
                await self._sleep_until(next_tick, now)
            elif ticks % self.config.fast_ticks_per_yield == 0:
                await asyncio.sleep(0)

    async def _sleep_until(self, t_s: float, now: Callable[[], float]) -> None:
        """Wait until ``now()`` reaches ``t_s`` (a robot clock that may run slower or faster
        than the wall's, or stop: a paused simulation gets no ticks)."""
        if self._clock is None:
            await asyncio.sleep(max(0.0, t_s - now()))
            return
        while (left := t_s - now()) > 0:
            await asyncio.sleep(min(0.01, left))

    def _tick(self) -> None:
        sample = self._backend.step()
        self._last_sample = sample
        self._emit(
            "telemetry",
            {"task_ref": self._task_ref(), "activity": self._activity, "sample": sample.to_dict()},
        )
        if self._activity_started_s is None:
            self._activity_started_s = sample.t_s
        elapsed_s = sample.t_s - self._activity_started_s
        if self._activity == "going_to":
            if not self._backend.busy:
                self._place = self._goal_place
                self._goal_place = None
                self._activity = "idle"
                self._emit("arrived", {"place": self._place, "pose": sample.robot_pose.to_dict()})
            elif elapsed_s > self.config.go_to_timeout_s:
                self._abandon(f"did not reach {self._goal_place!r} in {elapsed_s:.0f} s")
        elif self._activity == "task":
            if self._backend.task_done:
                self._finish_task()
            elif elapsed_s > self.config.task_timeout_s:
                self._abandon(f"task did not finish in {elapsed_s:.0f} s")

    def _abandon(self, message: str) -> None:
        task_ref = self._task_ref()
        self._halt_backend()
        self._activity = "idle"
        self._task = None
        self._goal_place = None
        self._emit("fault", {"message": message, "task_ref": task_ref})

    def _finish_task(self) -> None:
        task, condition = self._task, self._condition
        if task is None or condition is None:
            return
        samples = self._backend.task_samples()
        self._activity = "idle"
        self._task = None
        self._tasks_done += 1
        self._emit(
            "task_done",
            {
                "task_ref": task.task_ref,
                "aisle": task.aisle,
                "condition": self._condition_wire,
                "samples": len(samples),
                "duration_s": samples[-1].t_s - samples[0].t_s if samples else 0.0,
                # measured once, by the app, from the telemetry (see the module docstring)
                "metrics": None,
            },
        )
