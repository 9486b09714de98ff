"""A crossing of the paper's kind with the controller and the simulated base as two ROS 2
processes talking over Fast DDS, commanded like the study app does it (WebSocket link)."""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Callable

import pytest

from study_app.robot.link.client import RemoteRobot
from study_app.robot.link.interface import TaskSpec
from study_app.robot.params import RobotParams
from study_app.robot.types import Condition, CrossingMetrics, TelemetrySample
from tests.robot_link._harness import measured_metrics
from tests.ros2._harness import RosGraph

pytestmark = [pytest.mark.ros2, pytest.mark.slow]


async def run_task(url: str, condition: Condition, *, aisle: str = "left") -> CrossingMetrics:
    """Run one task; its crossing metrics as the app measures them from the telemetry."""
    robot = RemoteRobot(url)
    samples: list[TelemetrySample] = []
    await robot.connect()
    try:
        await robot.configure(condition)
        await robot.start_task(
            TaskSpec(task_ref="dds-1", aisle=aisle, robot_waits_at=f"top_of_{aisle}_aisle")
        )
        async with asyncio.timeout(90):
            async for event in robot.events():
                if event.kind == "telemetry" and event.payload["task_ref"] == "dds-1":
                    samples.append(TelemetrySample.from_dict(event.payload["sample"]))
                if event.kind == "task_done":
                    assert event.payload["samples"] == len(samples)
                    return measured_metrics(samples, aisle=aisle, condition=condition)
                assert event.kind != "fault", event.payload
    finally:
        await robot.close()
    raise AssertionError("no task_done")


def assert_crossing_properties(m: CrossingMetrics, condition: Condition, side: str) -> None:
    """The acceptance properties of the in-process crossing grid (tests/sweeps/crossing_grid.toml,
    checked by tests/sweep/test_project_grids.py)."""
    assert not m.collision
    assert m.min_clearance_m is not None and m.min_clearance_m > 0.0
    # never within the contact guard's wall margin of a shelf (in-process the grid keeps
    # wall_clearance_m - lane_tolerance_m; over DDS the scan and odometry come a little late)
    assert m.min_wall_clearance_m is not None
    assert m.min_wall_clearance_m >= RobotParams().safety.wall_margin_m
    assert m.step_start_distance_m is not None
    # over DDS the person is seen up to one scan (0.1 s) late: one tick more of walking
    assert 3.5 <= m.step_start_distance_m <= 4.0 + 0.05 + 0.15
    assert m.returned_to_middle and m.reached_goal and m.person_got_past
    if condition.rotation:
        assert m.rotation_start_t_cross_s is not None and m.rotation_start_t_cross_s <= 1.8
    else:
        assert m.max_heading_deg < 5.0
    if side == "same":
        assert m.robot_stopped_s >= 0.5 and m.person_waited_s > 0.0
        return
    if condition.rotation:
        assert m.heading_at_crossing_deg is not None
        assert 55.0 <= m.heading_at_crossing_deg <= 65.0
        assert m.rotation_done_before_crossing_s is not None
        assert m.rotation_done_before_crossing_s > 0.0
    if condition.slide:
        assert m.robot_speed_at_crossing_mps is not None and m.robot_speed_at_crossing_mps > 0.2
        # never stopped, also under load: a command reaching the base a tick late once made
        # the robot run 7 cm past its goal and back up, a 0.1 s "stop" (the navigator's goal
        # braking now leaves room for the base's lag: tests/robot/test_navigator.py)
        assert m.robot_stopped_s == 0.0
    else:
        assert m.robot_stopped_s > 0.5
    assert m.lateral_jitter_m < 0.005


@pytest.mark.parametrize(
    ("condition", "side"),
    [
        pytest.param(
            Condition.from_switches(rotation=True, slide=True), "left", id="rotation-slide-left"
        ),
        pytest.param(
            Condition.from_switches(rotation=False, slide=False), "right", id="none-right"
        ),
    ],
)
def test_a_crossing_over_dds_passes_the_crossing_properties(
    ros_graph: Callable[..., RosGraph], condition: Condition, side: str
) -> None:
    from geometry_msgs.msg import Twist

    graph = ros_graph(base_args=["--person-speed", "1.2", "--person-side", side])
    assert graph.probe is not None
    graph.probe.record(Twist, "/cmd_vel")
    metrics = asyncio.run(run_task(graph.url, condition))
    print(f"over DDS {condition.label}, person {side}: {metrics.to_dict()}")
    assert_crossing_properties(metrics, condition, side)

    # /cmd_vel: 10 Hz while the robot drives, within the body's limits
    body = RobotParams().body
    commands = graph.probe.messages("/cmd_vel")
    assert len(commands) > 100
    # every tick of the task sends one, zero commands included (waiting is commanded too)
    moving = [i for i, (_, c) in enumerate(commands) if abs(c.linear.x) + abs(c.linear.y) > 1e-3]
    task = commands[moving[0] : moving[-1] + 1]
    span_s = task[-1][0] - task[0][0]
    rate_hz = (len(task) - 1) / span_s
    assert 9.5 <= rate_hz <= 10.5, rate_hz
    gaps = sorted(b[0] - a[0] for a, b in zip(task, task[1:], strict=False))
    assert gaps[int(0.95 * len(gaps))] < 0.15  # no stalls of the loop
    for _, c in commands:
        assert math.hypot(c.linear.x, c.linear.y) <= body.max_linear_speed_mps + 1e-9
        assert abs(c.angular.z) <= body.max_angular_speed_radps + 1e-9


def test_a_crossing_over_dds_survives_beam_dropout_on_the_base(
    ros_graph: Callable[..., RosGraph],
) -> None:
    """``sim-base --sensor-fault dropout:0.3``: the base's /scan loses 30 % of its beams (issue
    12's fault, the same sensors as in process); the node's particle filter and scan tracker
    still give a crossing with the paper's properties."""
    from std_msgs.msg import String

    condition = Condition.from_switches(rotation=True, slide=False)
    graph = ros_graph(
        base_args=[
            "--person-speed",
            "1.2",
            "--person-side",
            "left",
            "--sensor-fault",
            "dropout:0.3",
        ],
    )
    assert graph.probe is not None
    graph.probe.record(String, "/study_app/sim/people")
    metrics = asyncio.run(run_task(graph.url, condition))
    print(f"over DDS, beam dropout 0.3, {condition.label}: {metrics.to_dict()}")
    assert_crossing_properties(metrics, condition, "left")
    truths = [json.loads(msg.data) for _, msg in graph.probe.messages("/study_app/sim/people")]
    assert any("beam_dropout" in t["faults_active"] for t in truths)


def test_a_scenario_on_the_simulated_base(ros_graph: Callable[..., RosGraph]) -> None:
    """``sim-base --scenario two_people``: both people walk at the robot's departure, 1.5 s
    apart; the robot lets both pass without touching anyone."""
    condition = Condition.from_switches(rotation=True, slide=True)
    graph = ros_graph(base_args=["--scenario", "two_people"])
    metrics = asyncio.run(run_task(graph.url, condition))
    assert not metrics.collision and metrics.reached_goal
    assert metrics.min_clearance_m is not None and metrics.min_clearance_m > 0.0
    assert graph.probe is not None
    import json

    seen = max(
        len(json.loads(m.data)["people"]) for _, m in graph.probe.messages("/study_app/sim/people")
    )
    assert seen == 2
