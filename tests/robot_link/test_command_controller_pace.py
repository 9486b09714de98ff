"""The command controller's real-time loop after a stall: no burst of catch-up ticks (each
command is planned for one tick; 40 ms apart they broke the acceleration limit, issue 20)."""

from __future__ import annotations

import asyncio
import time
from typing import Any

from study_app.robot.link import messages as m
from study_app.robot.link.command_controller import CommandController, ControllerConfig
from study_app.robot.params import RobotParams
from study_app.robot.types import Condition, Pose, TelemetrySample, Twist, VelocityCommand
from study_app.robot.world import load_world

WORLD = load_world("senft2020_store")


class StallingBackend:
    """A robot that drives forever; its ``stall_at``-th tick blocks the loop for 0.45 s."""

    def __init__(self, stall_at: int | None = 5) -> None:
        self.stall_at = stall_at
        self.robot_pose = WORLD.place("top_of_left_aisle").pose
        self.busy = False
        self.task_done = False
        self.ticks: list[float] = []  # wall time of each tick

    def set_condition(self, condition: Condition) -> None:
        pass

    def go_to(self, place_name: str) -> None:
        self.busy = True

    def start_commanded_task(self, **_: Any) -> None:
        self.busy = True

    def stop(self) -> None:
        self.busy = False

    def step(self) -> TelemetrySample:
        self.ticks.append(time.monotonic())
        if len(self.ticks) == self.stall_at:
            time.sleep(0.45)
        return TelemetrySample(
            t_s=0.1 * len(self.ticks),
            robot_pose=Pose(0.0, 0.0, 0.0),
            robot_velocity=Twist(),
            command=VelocityCommand(),
            phase="free",
        )

    def task_samples(self) -> list[TelemetrySample]:
        return []


def test_after_a_stall_the_ticks_stay_a_tick_apart() -> None:
    backend = StallingBackend()

    async def body() -> None:
        controller = CommandController(
            backend=backend,  # type: ignore[arg-type]
            world=WORLD,
            params=RobotParams(),
            kind="test",
            config=ControllerConfig(realtime=True),
        )
        await controller.start()
        command = m.command_message("go_to", 1, place="top_of_right_aisle")
        reply = controller.handle(m.parse_command(m.encode(command)))
        assert reply["ok"], reply
        while len(backend.ticks) < 12:
            await asyncio.sleep(0.05)
        await controller.close()

    asyncio.run(body())
    gaps = [b - a for a, b in zip(backend.ticks, backend.ticks[1:], strict=False)]
    assert gaps[4] >= 0.45  # the stall itself
    # every other tick at least most of a tick after the one before: no catch-up burst
    assert min(gaps[:4] + gaps[5:]) >= 0.08, [round(g, 3) for g in gaps]


def test_ticks_follow_the_robots_clock_at_half_speed() -> None:
    """A simulation at half speed (ROS ``use_sim_time`` on ``/clock``): the ticks are 0.1 s
    apart on its clock, 0.2 s on the wall's - each tick's command gets its whole time."""
    backend = StallingBackend(stall_at=None)
    start = time.monotonic()

    def half_speed() -> float:
        return (time.monotonic() - start) / 2

    async def body() -> None:
        controller = CommandController(
            backend=backend,  # type: ignore[arg-type]
            world=WORLD,
            params=RobotParams(),
            kind="test",
            config=ControllerConfig(realtime=True),
            clock=half_speed,
        )
        await controller.start()
        command = m.command_message("go_to", 1, place="top_of_right_aisle")
        assert controller.handle(m.parse_command(m.encode(command)))["ok"]
        while len(backend.ticks) < 8:
            await asyncio.sleep(0.02)
        await controller.close()

    asyncio.run(body())
    wall = [b - a for a, b in zip(backend.ticks, backend.ticks[1:], strict=False)]
    assert min(wall) >= 0.18 and sorted(wall)[len(wall) // 2] < 0.3, wall
