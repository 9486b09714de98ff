"""RViz's two tools over DDS: "2D Pose Estimate" (/initialpose) and "2D Goal Pose" (/goal_pose)."""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable

import pytest

from study_app.robot.world import load_world
from tests.ros2._harness import RosGraph, pose_msg

pytestmark = [pytest.mark.ros2, pytest.mark.slow]


def _latest(graph: RosGraph, topic: str) -> dict:
    assert graph.probe is not None
    messages = graph.probe.messages(topic)
    return json.loads(messages[-1][1].data) if messages else {}


def test_initial_pose_then_goal_pose_is_reached(ros_graph: Callable[..., RosGraph]) -> None:
    from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped

    store = load_world("senft2020_store")
    start = store.place("top_of_right_aisle").pose
    # the base stands at the right aisle; the controller believes it is at the left one
    graph = ros_graph(base_args=["--no-person", "--start-place", "top_of_right_aisle"])
    probe = graph.probe
    assert probe is not None
    assert abs(_latest(graph, "/study_app/state")["pose"]["x_m"] - 0.475) < 0.1

    initial = probe.publisher(PoseWithCovarianceStamped, "/initialpose")
    goal = probe.publisher(PoseStamped, "/study_app/goal_pose")
    probe.wait_for(
        lambda: initial.get_subscription_count() > 0 and goal.get_subscription_count() > 0,
        timeout_s=20.0,
        what="the controller subscribing /initialpose and /study_app/goal_pose",
    )
    initial.publish(pose_msg(PoseWithCovarianceStamped, start.x_m, start.y_m, start.theta_rad))
    probe.wait_for(
        lambda: abs(_latest(graph, "/study_app/state")["pose"]["x_m"] - start.x_m) < 0.05,
        timeout_s=5.0,
        what="the pose estimate moving to /initialpose",
    )

    target = (2.4, 8.25, math.pi)  # in the top corridor, facing west
    goal.publish(pose_msg(PoseStamped, *target))
    probe.wait_for(
        lambda: _latest(graph, "/study_app/state")["activity"] != "idle",
        timeout_s=5.0,
        what="the controller taking the goal",
    )
    started = time.monotonic()
    probe.wait_for(
        lambda: _latest(graph, "/study_app/state")["activity"] == "idle",
        timeout_s=40.0,
        what="reaching the goal",
    )
    took_s = time.monotonic() - started
    truth = _latest(graph, "/study_app/sim/people")["robot"]["pose"]
    assert math.hypot(truth["x_m"] - target[0], truth["y_m"] - target[1]) < 0.1, truth
    assert abs(math.remainder(truth["theta_rad"] - target[2], 2 * math.pi)) < math.radians(5)
    assert took_s < 20.0


def test_a_goal_in_another_frame_is_refused(ros_graph: Callable[..., RosGraph]) -> None:
    from geometry_msgs.msg import PoseStamped

    graph = ros_graph(base_args=["--no-person"])
    probe = graph.probe
    assert probe is not None
    goal = probe.publisher(PoseStamped, "/study_app/goal_pose")
    probe.wait_for(
        lambda: goal.get_subscription_count() > 0,
        timeout_s=20.0,
        what="the controller subscribing /study_app/goal_pose",
    )
    msg = pose_msg(PoseStamped, 2.4, 8.25, 0.0)
    msg.header.frame_id = "odom"  # type: ignore[attr-defined]
    goal.publish(msg)
    time.sleep(1.5)
    assert _latest(graph, "/study_app/state")["activity"] == "idle"
    graph.probe = None
    probe.close()
    log = graph.robot.stop()
    assert "goal_pose in frame 'odom' refused" in log


def test_the_controller_stops_commanding_when_the_base_goes_silent(
    ros_graph: Callable[..., RosGraph],
) -> None:
    from geometry_msgs.msg import PoseStamped, Twist

    graph = ros_graph(base_args=["--no-person"])
    probe = graph.probe
    assert probe is not None
    probe.record(Twist, "/cmd_vel")
    goal = probe.publisher(PoseStamped, "/study_app/goal_pose")
    probe.wait_for(
        lambda: goal.get_subscription_count() > 0,
        timeout_s=20.0,
        what="the controller subscribing /study_app/goal_pose",
    )
    goal.publish(pose_msg(PoseStamped, 0.475, 2.0, -math.pi / 2))  # down the left aisle

    def moving() -> bool:
        return any(abs(c.linear.x) > 0.1 for _, c in probe.messages("/cmd_vel"))

    probe.wait_for(moving, timeout_s=10.0, what="the robot driving")
    assert graph.base.proc is not None
    graph.base.proc.kill()  # the base driver dies: no more /odom, no more /scan
    died = time.monotonic()
    time.sleep(2.0)
    late = [c for t, c in probe.messages("/cmd_vel") if t > died + 0.8]
    assert late, "the controller keeps publishing while its task lasts"
    assert all(c.linear.x == 0.0 and c.linear.y == 0.0 and c.angular.z == 0.0 for c in late)
