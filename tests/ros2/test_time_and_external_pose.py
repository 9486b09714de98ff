"""Time and an outside pose over DDS (issue 20): the control loop on a half-speed /clock, no
burst of commands after the controller stalls, and the pose taken from /amcl_pose as Nav2's
AMCL publishes it (--localisation external).

No AMCL runs here (Nav2 has no wheels on the package index): the probe publishes
geometry_msgs/PoseWithCovarianceStamped on /amcl_pose in the map frame, which is all the node
reads of AMCL.
"""

from __future__ import annotations

import json
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from study_app.robot.params import RobotParams
from study_app.robot.world import load_world
from tests.ros2._harness import Probe, RosGraph, pose_msg, start_all

pytestmark = [pytest.mark.ros2, pytest.mark.slow]

BODY = RobotParams().body
# one control period: the navigator limits each command's change to the acceleration limit
# times this (what the base gets, however late a command arrives)
DT_S = 1.0 / RobotParams().planner.rate_hz
MAX_STEP_MPS = BODY.max_linear_accel_mps2 * DT_S + 1e-6


def _latest(probe: Probe, topic: str) -> dict[str, Any]:
    messages = probe.messages(topic)
    return json.loads(messages[-1][1].data) if messages else {}


def _steps(commands: list[tuple[float, Any]]) -> list[float]:
    """Change of the commanded speed from one /cmd_vel to the next, m/s (the speed: the
    commands are in the body frame, which turns with the robot while the world-frame
    velocity the limit applies to need not change)."""
    return [
        abs(math.hypot(b.linear.x, b.linear.y) - math.hypot(a.linear.x, a.linear.y))
        for (_, a), (_, b) in zip(commands, commands[1:], strict=False)
    ]


def _goal_publisher(probe: Probe) -> Any:
    from geometry_msgs.msg import PoseStamped

    goal = probe.publisher(PoseStamped, "/study_app/goal_pose")
    probe.wait_for(
        lambda: goal.get_subscription_count() > 0,
        timeout_s=20.0,
        what="the controller subscribing /study_app/goal_pose",
    )
    return goal


def _drive(probe: Probe, goal: Any, target: tuple[float, float, float], timeout_s: float) -> None:
    from geometry_msgs.msg import PoseStamped

    goal.publish(pose_msg(PoseStamped, *target))
    probe.wait_for(
        lambda: _latest(probe, "/study_app/state").get("activity") != "idle",
        timeout_s=5.0,
        what="the controller taking the goal",
    )
    probe.wait_for(
        lambda: _latest(probe, "/study_app/state").get("activity") == "idle",
        timeout_s=timeout_s,
        what="reaching the goal",
    )


class HalfSpeedClock:
    """Publishes /clock from the probe, as a simulator does: 5 ms of simulated time every
    10 ms of wall time (half speed). Time advances by steps, never jumps: on a loaded machine
    it only runs slower."""

    step_s = 0.005
    period_s = 0.01

    def __init__(self, probe: Probe, *, start_s: float = 1000.0) -> None:
        from rosgraph_msgs.msg import Clock

        self._pub = probe.node.create_publisher(Clock, "/clock", 10)
        self._msg = Clock()
        self._t_s = start_s
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def now_s(self) -> float:
        return self._t_s

    def _run(self) -> None:
        while self._running:
            self._t_s += self.step_s
            t = self._t_s
            self._msg.clock.sec = int(t)
            self._msg.clock.nanosec = int(round((t - int(t)) * 1e9))
            self._pub.publish(self._msg)
            time.sleep(self.period_s)

    def stop(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)


@pytest.fixture
def sim_time_graph() -> Iterator[tuple[RosGraph, HalfSpeedClock]]:
    """sim-base and controller both on use_sim_time, the probe's clock at half speed."""
    from geometry_msgs.msg import Twist
    from std_msgs.msg import String

    sim_time = ["--param", "use_sim_time:=true"]
    graph = RosGraph(base_args=["--no-person", *sim_time], robot_args=sim_time)
    clock: HalfSpeedClock | None = None
    try:
        start_all(graph.base, graph.robot)
        graph.probe = probe = Probe(graph.domain_id)
        probe.record(String, "/study_app/state")
        probe.record(String, "/study_app/sim/people")
        probe.record(Twist, "/cmd_vel")
        clock = HalfSpeedClock(probe)
        probe.wait_for(
            lambda: bool(probe.messages("/study_app/state")),
            timeout_s=30.0,
            what="the controller's first /study_app/state on /clock",
        )
        yield graph, clock
    finally:
        if clock is not None:
            clock.stop()
        logs = graph.stop()
        if logs.strip():
            print(f"--- ROS graph on domain {graph.domain_id}:\n{logs}")


def test_on_a_half_speed_clock_the_loop_follows_it(
    sim_time_graph: tuple[RosGraph, HalfSpeedClock],
) -> None:
    """0.5 m down the left aisle and a 60 degree turn, on a /clock at half speed: the ticks come
    10 per simulated second (about 5 per wall second), and the turn is the whole 60 degrees
    (with the loop on the wall clock it reached 53.5)."""
    graph, clock = sim_time_graph
    probe = graph.probe
    assert probe is not None
    start = load_world("senft2020_store").place("top_of_left_aisle").pose
    target = (start.x_m, start.y_m - 0.5, start.theta_rad + math.radians(60.0))
    goal = _goal_publisher(probe)
    sim_started = clock.now_s()
    wall_started = time.monotonic()
    _drive(probe, goal, target, timeout_s=40.0)
    sim_took = clock.now_s() - sim_started
    wall_took = time.monotonic() - wall_started
    truth = _latest(probe, "/study_app/sim/people")["robot"]["pose"]
    assert math.hypot(truth["x_m"] - target[0], truth["y_m"] - target[1]) < 0.05, truth
    assert abs(math.remainder(truth["theta_rad"] - target[2], 2 * math.pi)) < math.radians(3.0)
    commands = [
        (t, c)
        for t, c in probe.messages("/cmd_vel")
        if wall_started <= t and abs(c.linear.x) + abs(c.linear.y) + abs(c.angular.z) > 1e-3
    ]
    assert len(commands) > 10
    # the simulated time ran at most at ~half the wall's pace (slower on a loaded machine),
    # and the commands came 10 per simulated second: the loop follows /clock, not the wall
    assert sim_took <= 0.6 * wall_took, (sim_took, wall_took)
    per_sim_s = len(commands) / sim_took
    assert 8.0 <= per_sim_s <= 11.0, (per_sim_s, len(commands), sim_took)
    assert max(_steps(commands)) <= MAX_STEP_MPS


def test_the_pose_from_amcl_then_a_stall_without_a_burst(
    ros_graph: Callable[..., RosGraph],
) -> None:
    """--localisation external: /amcl_pose (map frame, as AMCL publishes it) sets the pose.
    The base stands at the right aisle while the node starts believing it is at the left
    one; AMCL's pose puts it right (the laser's preflight is checked there: it used to refuse
    the drive, checking the --start-place AMCL had corrected), the node's own filter tracks
    from there, and a goal is reached from it.

    Then, on the same graph, the controller process is frozen for 0.5 s mid-drive (SIGSTOP):
    afterwards the commands come a control period apart, each within the acceleration limit
    of the last (it used to catch up with ticks 40 ms apart, 2 m/s^2 against the 0.8 limit,
    and, after holding still for the stale inputs, jumped from 0 back to 0.6 m/s)."""
    from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Twist

    store = load_world("senft2020_store")
    start = store.place("top_of_right_aisle").pose
    graph = ros_graph(
        base_args=["--no-person", "--start-place", "top_of_right_aisle"],
        robot_args=["--localisation", "external"],
    )
    probe = graph.probe
    assert probe is not None

    def pose_x() -> float:
        return float(_latest(probe, "/study_app/state")["pose"]["x_m"])

    assert abs(pose_x() - store.place("top_of_left_aisle").pose.x_m) < 0.1
    amcl = probe.publisher(PoseWithCovarianceStamped, "/amcl_pose")
    probe.wait_for(
        lambda: amcl.get_subscription_count() > 0,
        timeout_s=20.0,
        what="the controller subscribing /amcl_pose",
    )
    amcl.publish(pose_msg(PoseWithCovarianceStamped, start.x_m, start.y_m, start.theta_rad))
    probe.wait_for(
        lambda: abs(pose_x() - start.x_m) < 0.03, timeout_s=5.0, what="the pose set by /amcl_pose"
    )
    target = (start.x_m, start.y_m - 1.0, start.theta_rad)
    goal = _goal_publisher(probe)
    _drive(probe, goal, target, timeout_s=20.0)
    truth = _latest(probe, "/study_app/sim/people")["robot"]["pose"]
    assert math.hypot(truth["x_m"] - target[0], truth["y_m"] - target[1]) < 0.05, truth

    # the stall: 3.5 m further down the aisle, frozen at speed
    probe.record(Twist, "/cmd_vel")
    goal.publish(pose_msg(PoseStamped, start.x_m, start.y_m - 4.5, start.theta_rad))
    probe.wait_for(
        lambda: any(abs(c.linear.x) > 0.5 for _, c in probe.messages("/cmd_vel")),
        timeout_s=10.0,
        what="the robot at speed",
    )
    assert graph.robot.proc is not None
    graph.robot.proc.send_signal(signal.SIGSTOP)
    time.sleep(0.5)
    graph.robot.proc.send_signal(signal.SIGCONT)
    resumed = time.monotonic()
    time.sleep(1.5)
    after = [(t, c) for t, c in probe.messages("/cmd_vel") if t >= resumed - 0.05]
    assert len(after) >= 10, len(after)
    # the first second after the stall: about ten commands, not a burst of catch-up ticks
    first_second = [t for t, _ in after if t < resumed + 1.0]
    assert len(first_second) <= 12, [round(t - resumed, 3) for t in first_second]
    assert max(_steps(after)) <= MAX_STEP_MPS, _steps(after)
